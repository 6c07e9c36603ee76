"""carl_lib: the library behind the CARL replication notebooks.

Modules: ``config`` (profiles), ``ring`` (geometry and state arrays), ``sumo_ring`` (SUMO through libsumo),
``controllers`` (IDM, FollowerStopper, PIwS, BCM, LACC and their registry), ``control`` (one fleet control step),
``perturbations``, ``metrics``, ``rollout`` and ``grid`` (evaluation), ``tables`` and ``figures`` (exports),
``artifacts`` (atomic writes and provenance), ``notebooks`` (papermill runner).
"""

__version__ = "0.1.0"

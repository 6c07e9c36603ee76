"""carl_lib: the library behind the CARL replication notebooks.

Subpackages by concern: ``sim`` (the ring, SUMO through libsumo, its NumPy twin, one fleet control step),
``controllers``, ``perturbation``, ``congestion`` (the classifier), ``models`` (the behavioural-cloning model),
``evaluation`` (methods, rollouts, the grid, metrics), ``reporting`` (Table II, claims, figures, the comparison and
the attribution), ``rl`` (settings, environments, training, policies, parity), ``authors`` (the original authors'
models), ``i24`` (the I-24 MOTION pipeline); ``config`` (profiles), ``products`` (where products live),
``artifacts``, ``parallel``, ``verify``, ``notebooks`` (the papermill runner).

Importing it pins the numeric platform first (:mod:`carl_lib.numeric_platform`): the same profile gives the
same bytes on any x86-64 CPU that runs AVX2.
"""

from carl_lib import numeric_platform

numeric_platform.pin()

__version__ = "0.1.0"

"""carl_lib: the library behind the CARL replication notebooks.

Subpackages by concern: ``sim`` (the ring, SUMO through libsumo, its NumPy twin, one fleet control step),
``controllers``, ``perturbation``, ``congestion`` (the classifier), ``models`` (the behavioural-cloning model),
``evaluation`` (methods, rollouts, the grid, metrics), ``reporting`` (Table II, claims, figures, the comparison and
the attribution), ``rl`` (settings, environments, training, policies, parity), ``authors`` (the original authors'
models), ``i24`` (the I-24 MOTION pipeline); ``config`` (profiles), ``products`` (where products live),
``artifacts``, ``parallel``, ``verify``, ``notebooks`` (the papermill runner).
"""

__version__ = "0.1.0"

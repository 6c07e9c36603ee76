"""RL robot vehicles: the settings as objects, a task stepping rings of them, environments, training, policies.

Importing the package registers the RL methods (``wu``, ``ours_safety``, ``ours_efficiency`` and the same three
with the authors' policies, ``*_authors``) with the rollout engine (:mod:`carl_lib.rl.methods`).
"""

from carl_lib.rl import methods as _methods  # noqa: F401  (registers the RL methods)

"""Evaluation: the method registry, one rollout, the parallel resumable grid, the paper's metrics, driving checks.

Nothing here imports the RL package: RL methods register themselves in :mod:`carl_lib.evaluation.methods`.
"""

"""RL robot vehicles: the paper's settings as pure functions, a task that steps rings of them, and environments."""

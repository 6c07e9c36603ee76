"""Perturbations of the human vehicles: the sampler ring runs use, the event statistics of real (or stand-in)
trajectories that set its ranges, and the wiring of notebooks 03/04's models into ring runs."""

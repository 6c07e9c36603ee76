"""Notebook 01, the car-following filter: a day of I-24 MOTION trajectories (or the synthetic stand-in day) to the
car-following samples every later stage of the data reads."""

from carl_lib import products
from carl_lib.stages.stage import Stage

STAGE = Stage(products.FILTER, products=("samples",), seed=lambda cfg: cfg.i24.synthetic_seed)

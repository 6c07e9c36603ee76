"""Notebook 08, beyond the paper: penetration x density, with the perturbations and policies notebook 07 uses."""

from carl_lib import products
from carl_lib.stages.results import EVALUATION_INPUTS, evaluation_config
from carl_lib.stages.stage import Stage

STAGE = Stage(products.SWEEP, products=("rollouts_sweep",), optional=EVALUATION_INPUTS)

__all__ = ["STAGE", "evaluation_config"]

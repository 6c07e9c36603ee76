"""Notebook 03, the behavioural-cloning model of the samples' close-headway driving."""

from carl_lib import products
from carl_lib.stages.stage import Stage

STAGE = Stage(products.IMITATION, products=("bc_model",), requires=("samples",))

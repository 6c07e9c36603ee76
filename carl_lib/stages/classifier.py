"""Notebook 05, the congestion-stage classifier, trained on rings it simulates."""

from carl_lib import products
from carl_lib.stages.stage import Stage

STAGE = Stage(products.CLASSIFIER, products=("classifier",))

"""Notebook 02, Fig. 1: the samples' accelerations against the IDM ring's."""

from carl_lib import products
from carl_lib.stages.stage import Stage

STAGE = Stage(products.HISTOGRAM, products=(), requires=("samples",))

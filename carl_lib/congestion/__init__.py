"""The congestion-stage classifier: zone inputs and the labelling rule, its training data from SUMO rings, the MLP."""

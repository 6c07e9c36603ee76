"""Reporting: Table II, the paper's claims, Fig. 1 and Fig. 4, and the one figure style."""

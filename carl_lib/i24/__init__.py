"""I-24 MOTION trajectory data: streaming reader, synthetic stand-in day, car-following filter.

Units in the files are feet and Unix seconds at 25 Hz; westbound (direction -1) vehicles move toward decreasing
x; there is no lane or leader field. Data: Gloudemans et al. 2023, "I-24 MOTION: An instrument for freeway
traffic science", Transportation Research Part C 155:104311 (I-24 MOTION Data Use Agreement).
"""

FEET_TO_M = 0.3048
FRAME_S = 0.04
"""The dataset's native sampling step (25 Hz)."""

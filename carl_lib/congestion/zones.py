"""Congestion stages from the RV's sensing zone (paper §Congestion Classifier; the rule of facts §5).

Zone input layout (``max_rows`` x 2, flattened row-major as [p0, v0, p1, v1, ...], padded with -1):
row 0 is the RV itself, (0, v_rv / speed_scale); row i >= 1 is the i-th vehicle ahead within ``zone_m``,
(distance ahead / zone_m, (v_i - v_rv) / speed_scale). Positions are front bumpers. The paper asks for relative
position and velocity of the zone vehicles; the RV's own row keeps its absolute speed so that the level of
traffic speed stays visible to the classifier.

Labels, from the monotonicity of the spacings downstream of the RV (asymmetric driving theory):
0 Leaving, 1 Forming, 2 Free flow, 3 Congested, 4 Undefined, 5 No vehicle.
"""

from __future__ import annotations

import numpy as np

from carl_lib.config import CongestionConfig

LABELS = ("Leaving", "Forming", "Free flow", "Congested", "Undefined", "No vehicle")
ABBREVIATIONS = ("L", "F", "FF", "C", "U", "N")
LEAVING, FORMING, FREE_FLOW, CONGESTED, UNDEFINED, NO_VEHICLE = range(6)


def label_spacings(spacings: np.ndarray, rule: CongestionConfig) -> int:
    """The stage of one zone from its spacings d_i (metres, centre to centre, going downstream from the RV).

    Leaving: 1.05 d_i < d_{i+1} for all i; Forming: d_i > 1.1 d_{i+1} for some i; Free flow: all d >= 1.45 g;
    Congested: all d <= 1.2 g (g = 6.8 m). Free flow overrides Leaving and Forming, Congested overrides Forming;
    of what remains the first in the order L, F, FF, C wins, and Undefined if none holds. With one vehicle ahead
    there is one spacing and the Leaving test holds vacuously (as in the original).
    """
    d = np.asarray(spacings, dtype=float)
    if d.size == 0:
        return NO_VEHICLE
    g = rule.reference_spacing_m
    free = bool(np.all(d >= rule.free_flow_factor * g))
    congested = bool(np.all(d <= rule.congested_factor * g))
    leaving = bool(np.all(rule.leaving_ratio * d[:-1] < d[1:])) and not free
    forming = bool(np.any(d[:-1] > rule.forming_ratio * d[1:])) and not (free or congested)
    for label, holds in ((LEAVING, leaving), (FORMING, forming), (FREE_FLOW, free), (CONGESTED, congested)):
        if holds:
            return label
    return UNDEFINED


def zone_inputs(ahead_m: np.ndarray, speeds: np.ndarray, rv_speed: np.ndarray, rule: CongestionConfig) -> np.ndarray:
    """Zone inputs of T snapshots, shape (T, 2 * max_rows); see the module docstring for the layout.

    ``ahead_m`` (T, K): distances from the RV's front bumper to the front bumpers of the K vehicles ahead,
    nearest first; ``speeds`` (T, K) their speeds; ``rv_speed`` (T,).
    """
    T = ahead_m.shape[0]
    rows = rule.max_rows - 1
    k = min(rows, ahead_m.shape[1])
    inside = (ahead_m[:, :k] > 0) & (ahead_m[:, :k] <= rule.zone_m)
    X = np.full((T, rule.max_rows, 2), -1.0)
    X[:, 0, 0] = 0.0
    X[:, 0, 1] = rv_speed / rule.speed_scale_mps
    X[:, 1 : k + 1, 0] = np.where(inside, ahead_m[:, :k] / rule.zone_m, -1.0)
    X[:, 1 : k + 1, 1] = np.where(inside, (speeds[:, :k] - rv_speed[:, None]) / rule.speed_scale_mps, -1.0)
    return X.reshape(T, -1)


def zone_features(
    ahead_m: np.ndarray, speeds: np.ndarray, rv_speed: np.ndarray, rule: CongestionConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Zone inputs (as :func:`zone_inputs`) and the rule's labels of T snapshots."""
    X = zone_inputs(ahead_m, speeds, rv_speed, rule)
    inside = (ahead_m > 0) & (ahead_m <= rule.zone_m)
    inside[:, rule.max_rows - 1 :] = False  # at most max_rows - 1 vehicles fit the layout
    n_inside = inside.sum(axis=1)
    y = np.empty(len(X), dtype=np.int64)
    for t in range(len(X)):  # the rule is sequential per snapshot; a few microseconds each
        points = np.concatenate(([0.0], ahead_m[t, : n_inside[t]]))
        y[t] = label_spacings(np.diff(points), rule)
    return X, y

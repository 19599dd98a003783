"""The clearance the reference keeps between drones where the certificate holds them to a beat.

Kept apart from :mod:`swarmgpt.motion.separation` (which needs the timeline) so that formations
can size themselves by it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: Scaled distance every two drones keep at an action's end beat. The filter keeps them
#: ≥ 1.15 (its envelope inflated by what the flown curve can add between knots, see
#: safety.problem.derived_margins; tests/test_motion_separation.py ties the two), plus room to
#: arrive on the beat without pushing each other.
BEAT_CLEARANCE = 1.2


def close_pairs(points: np.ndarray, theta: np.ndarray, within: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of points closer than ``within`` in the envelope-scaled metric ‖(p_i − p_j)/Θ‖.

    Args:
        points: shape (n, 3), m.
        theta: Θ per axis, shape (3,), m.
        within: scaled distance (dimensionless).

    Returns:
        pairs (k, 2) with i < j, sorted by distance, and their scaled distances (k,).
    """
    scaled = points / np.asarray(theta, dtype=float)
    pairs = cKDTree(scaled).query_pairs(within, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros((0, 2), dtype=int), np.zeros(0)
    dist = np.linalg.norm(scaled[pairs[:, 0]] - scaled[pairs[:, 1]], axis=1)
    keep = dist < within
    order = np.argsort(dist[keep])
    return pairs[keep][order], dist[keep][order]


def leaves_room(points: np.ndarray, theta: np.ndarray) -> bool:
    """Whether every two of ``points`` (shape (n, 3), m) keep :data:`BEAT_CLEARANCE`: the check
    an action's end must pass, for one group of drones."""
    return points.shape[0] < 2 or close_pairs(points, theta, BEAT_CLEARANCE)[0].size == 0

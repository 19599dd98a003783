"""Crossings people design, judged by the certificate: the two plans of issue 11 that failed
between knots, a small-envelope crossing, and the neighbour choice that resolves crowds."""

import jax.numpy as jnp
import numpy as np
import pytest

from swarmgpt.config import SwarmConfig, arena_for
from swarmgpt.safety import certify, filter_reference, scenes
from swarmgpt.safety.filter import select_neighbours
from swarmgpt.safety.problem import solver_settings


def _run(reference, radii=(0.125, 0.125, 0.3)):
    start = np.asarray(reference.pos[:, 0], dtype=float)
    config = SwarmConfig(positions=start, arena=arena_for(start), radii=radii)
    trajectories = filter_reference(reference, config)
    return trajectories, certify(trajectories, config, reference)


def test_neighbours_are_chosen_earlier_drones_first_and_crowding_is_named():
    x = np.arange(6) * 0.05  # six drones on a line, all near each other
    positions = np.stack([x, np.zeros(6), np.ones(6)], axis=1)
    config = SwarmConfig(positions=positions, arena=arena_for(positions)).with_filter(max_neighbours=3)
    settings = solver_settings(config)
    K = settings.horizon
    plans = jnp.asarray(np.repeat(positions[:, :, None], K + 1, axis=2))
    index, mask, crowded = select_neighbours(plans, plans[:, :, 1:], settings)
    index, mask, crowded = np.asarray(index), np.asarray(mask), np.asarray(crowded)
    assert mask.all()
    # Drone 2 first takes both drones that solve before it, then the nearest after it.
    assert set(index[2]) == {0, 1, 3}
    # Drone 5 has five near drones before it and three slots: the nearest three, and it says so.
    assert set(index[5]) == {2, 3, 4} and crowded[5]
    # Up to drone 3, every near drone before it fits: nothing goes unchecked.
    assert not crowded[:4].any() and crowded[4:].all()


@pytest.mark.slow
def test_the_circle_crossing_of_issue_11_is_certified():
    """8 drones on a 1.4 m circle cross to the opposite side in 3 s and back, at the paper's
    separation: it reached 0.969 between knots before the filter constrained them."""
    trajectories, report = _run(scenes.antipodal_swap(8, 0.7, 1.2, 3.0))
    assert report.certified, report.verdict()
    assert report.min_scaled_distance >= 1.0 and report.max_speed_mps <= 1.73


#: Dense crossings are chaotic in float round-off (tests/test_safety_scenarios.py): the same
#: plan is certified or, at worst, one drone is a little late for one beat.
NEAR_MISS_M = 0.3


@pytest.mark.slow
def test_the_mirrored_grid_of_issue_11_is_safe_to_fly_and_on_the_beat_or_nearly():
    """An 8 × 8 grid at 0.6 m mirrored left-right in 6 s: 32 head-on pairs (0.956 before)."""
    start = scenes.grid(64, 0.6, 1.2)
    _, report = _run(scenes.transition(start, start * np.array([-1.0, 1.0, 1.0]), 6.0))
    assert report.safe, report.verdict()
    assert report.min_scaled_distance >= 1.0 and report.max_speed_mps <= 1.73
    assert report.violation_count <= 1 and report.max_waypoint_error_m <= NEAR_MISS_M, report.verdict()


@pytest.mark.slow
def test_a_crossing_at_a_small_envelope_is_safe_to_fly():
    """The same circle crossing at 0.15 m side by side: the dense motion must keep apart however
    fast the pairs pass (it collided at 0.72 when only the knots were constrained); late beats are
    allowed, and named."""
    _, report = _run(scenes.antipodal_swap(8, 0.7, 1.2, 3.0), radii=(0.075, 0.075, 0.18))
    assert report.safe, report.verdict()
    assert report.min_scaled_distance >= 1.0
    assert all(v.kind == "waypoint" and v.drones for v in report.violations)

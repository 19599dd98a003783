"""The crowded crossings of a reference, spread out for the whole swarm before the filter."""

import numpy as np
import pytest

from swarmgpt.config import ConfigError, SwarmConfig, arena_for, load_config
from swarmgpt.safety import certify, filter_reference, scenes
from swarmgpt.safety.filter import _control_rate_reference
from swarmgpt.safety.spread import (MARGIN, free_weights, n_control_points, near_contacts, spline_weights,
                                    spread_crossings)

THETA = np.array([0.25, 0.25, 0.6])  # the default pairwise envelope, m
DT = 0.125  # s, the filter's control step
V_MAX = 1.6  # m/s
BOX_LO, BOX_HI = np.array([-5.0, -5.0, 0.3]), np.array([5.0, 5.0, 2.6])


def _row_swap(n: int = 8, move_s: float = 6.0):
    """``n`` drones on one line at 0.6 m fly to their mirror images: all meet at the centre at once."""
    start = np.stack([(np.arange(n) - (n - 1) / 2) * 0.6, np.zeros(n), np.full(n, 1.2)], axis=1)
    return scenes.transition(start, start * np.array([-1.0, 1.0, 1.0]), move_s)


def _spread(reference):
    ref_pos = _control_rate_reference(reference, 1 / DT)
    return ref_pos, spread_crossings(ref_pos, DT, reference.waypoint_times, reference.waypoint_mask, THETA,
                                     V_MAX, BOX_LO, BOX_HI)


def test_a_drone_is_free_to_move_only_away_from_its_beats_and_outside_the_window():
    times = np.array([1.0, 3.0])
    mask = np.array([[True, True], [False, True]])
    weights = free_weights(41, DT, times, mask)  # 5 s
    t = np.arange(41) * DT
    for n, pins in enumerate(([0.0, 1.0, 3.0, 5.0], [0.0, 3.0, 5.0])):
        assert np.all(weights[n, np.isin(t, pins)] == 0.0)
    # Drone 1's first waypoint is not enforced: it is free there.
    assert weights[1, 8] == 1.0 and weights[0, 8] == 0.0
    assert weights[0, 16] == 1.0  # 1 s from both of its beats
    # Rising without a kink: the first difference grows from ~0 next to a beat.
    assert 0 < weights[0, 9] < 0.05 < weights[0, 10]
    inside = free_weights(41, DT, times, mask, window=(2.0, 4.5))
    assert np.all(inside[:, t <= 2.0] == 0.0) and np.all(inside[:, t >= 4.5] == 0.0)
    # Rising from the window's edges too, without a jump.
    assert np.abs(np.diff(inside, axis=1)).max() < 0.25 and inside.max() > 0.4


def test_the_offsets_spline_is_a_smooth_partition_of_unity():
    weights = spline_weights(4)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-12)
    assert weights.shape == (4, 4) and np.all(weights >= 0)
    # One control point lifted: the curve rises and falls without a jump between blocks (step
    # q·4 + 3 on points q … q + 3 is followed by step (q + 1)·4 on points q + 1 … q + 4).
    points = np.zeros(n_control_points(40, 4))
    points[5] = 1.0
    curve = np.concatenate([weights @ points[q:q + 4] for q in range(10)])
    assert curve.max() == pytest.approx(2 / 3) and np.abs(np.diff(curve)).max() < 0.2


def test_a_reference_whose_drones_never_touch_is_left_as_it_is():
    start = scenes.grid(16, 0.6, 1.2)
    reference = scenes.transition(start, start + [1.0, 0.0, 0.0], 4.0)  # the grid moves as one
    ref_pos, spread = _spread(reference)
    assert spread.pos is ref_pos or np.array_equal(spread.pos, ref_pos)
    assert np.all(spread.offset_m == 0.0) and spread.before >= 1.0


def test_drones_meeting_at_one_point_are_kept_apart_off_their_beats_within_the_limits():
    reference = _row_swap()
    ref_pos, spread = _spread(reference)
    assert spread.before < 0.05  # the reference puts all eight on one point
    weights = free_weights(ref_pos.shape[1], DT, reference.waypoint_times, reference.waypoint_mask)
    free = weights.copy()
    free[:] = 1.0
    i, j, step = near_contacts(spread.pos, THETA, 2.0, free).T
    distance = np.linalg.norm((spread.pos[i, step] - spread.pos[j, step]) / THETA, axis=-1)
    free_now = (weights[i, step] > 0) | (weights[j, step] > 0)
    assert distance[free_now].min() >= 0.97 * MARGIN, distance[free_now].min()
    assert spread.after >= 0.97 * MARGIN
    # The beats (where every weight is 0) are where the design put them.
    pinned = weights == 0.0
    np.testing.assert_array_equal(spread.pos[pinned], ref_pos[pinned])
    speed = np.linalg.norm(np.diff(spread.pos, axis=1), axis=-1) / DT
    assert speed.max() <= V_MAX * 1.01
    assert np.all(spread.pos >= BOX_LO - 0.01) and np.all(spread.pos <= BOX_HI + 0.01)
    assert np.all(spread.offset_m > 0.05)  # every drone of the row made room
    again = _spread(reference)[1]
    np.testing.assert_array_equal(again.pos, spread.pos)  # seeded


def test_a_crossing_spread_flies_on_the_beat_and_the_trajectories_say_how_far():
    reference = _row_swap()
    start = np.asarray(reference.pos[:, 0])
    config = SwarmConfig(positions=start, arena=arena_for(start), radii=(0.125, 0.125, 0.3))
    trajectories = filter_reference(reference, config)
    report = certify(trajectories, config, reference)
    assert report.certified, report.verdict()
    assert trajectories.spread_m.shape == (8,) and trajectories.spread_m.min() > 0.05
    off = filter_reference(reference, config.with_filter(spread_crossings=False))
    assert np.all(off.spread_m == 0.0)


def test_spread_crossings_is_a_boolean_in_the_config(tmp_path):
    path = tmp_path / "swarm.toml"
    path.write_text("[swarm]\ndrones = 4\n[filter]\nspread_crossings = false\n")
    assert load_config(path).filter.spread_crossings is False
    path.write_text("[swarm]\ndrones = 4\n[filter]\nspread_crossings = 1\n")
    with pytest.raises(ConfigError, match="spread_crossings must be true or false"):
        load_config(path)

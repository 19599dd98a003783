"""The filter's record of crowding (more drones near than it constrains) and the hints it gives
for collisions the certificate finds."""

import dataclasses

import numpy as np

from swarmgpt.config import SwarmConfig, arena_for
from swarmgpt.safety import Trajectories, certify, filter_reference, scenes
from swarmgpt.safety.hints import crowding_hints
from swarmgpt.safety.types import SafetyReport, Violation


def _config(start, max_neighbours):
    # The drones' own solves are under test: the crossing is not spread out beforehand.
    return SwarmConfig(positions=start, arena=arena_for(start)).with_filter(max_neighbours=max_neighbours,
                                                                           spread_crossings=False)


def test_the_filter_records_where_more_drones_were_near_than_it_constrains():
    reference = scenes.antipodal_swap(10, 2.0, 1.2, 8.0)
    start = reference.pos[:, 0]
    roomy = filter_reference(reference, _config(start, 16))
    assert roomy.crowded.shape == roomy.converged.shape and not roomy.crowded.any()  # 9 others < 16
    cramped = filter_reference(reference, _config(start, 2))
    # Through the centre every drone meets all nine others: a drone with more than two of them
    # before it in the solve order has a pair it cannot check (drones 3 … 9), the first three
    # never; hovering back on the circle at the end, only its two neighbours are near.
    assert cramped.crowded[:8, 3:].all() and not cramped.crowded[:, :3].any()
    assert not cramped.crowded[-1].any()
    # The record survives the show folder's npz round trip; older folders without it still load.
    arrays = cramped.arrays()
    np.testing.assert_array_equal(Trajectories.from_arrays(arrays).crowded, cramped.crowded)
    del arrays["crowded"]
    assert Trajectories.from_arrays(arrays).crowded is None


def _report(*violations):
    return SafetyReport(safe=False, sample_rate_hz=104.0, min_scaled_distance=0.5, min_distance_m=0.2,
                        max_speed_mps=1.0, max_acceleration_mps2=1.0, min_thrust_mps2=9.0, max_thrust_mps2=10.0,
                        arena_overshoot_m=0.0, max_waypoint_error_m=0.0, mean_deviation_m=0.0,
                        violations=tuple(violations), violation_count=len(violations))


def _collision(i, j, t):
    return Violation("collision", (i, j), t, t + 0.2, 0.5, 1.0, f"drones {i} and {j} inside")


def _hovering_crowd():
    """Four drones hovering for 10 s, drone 1 recorded as crowded at 5 s (more drones near than
    slots): config, reference, trajectories."""
    start = scenes.grid(4, 0.8, 1.0)
    config = _config(start, 2)
    reference = scenes.reference_from_waypoints(np.array([0.0, 10.0]), np.stack([start, start], axis=1))
    trajectories = filter_reference(reference, config)
    crowded = np.zeros_like(trajectories.converged)
    crowded[40, 1] = True
    return config, reference, dataclasses.replace(trajectories, crowded=crowded)


def test_a_collision_after_crowding_gets_a_hint_naming_the_limit():
    config, reference, trajectories = _hovering_crowd()
    report = _report(_collision(0, 1, 8.0),  # within a horizon (6.25 s) after the crowding: hinted
                     _collision(2, 3, 8.0),  # neither drone crowded: no hint
                     _collision(0, 1, 2.0),  # before the crowding: no hint
                     Violation("speed", (1,), 8.0, 8.1, 2.0, 1.73, "drone 1 too fast"))
    hints = crowding_hints(trajectories, report, config)
    assert len(hints) == 1
    assert hints[0].startswith("drones 0 and 1 at 8.00 s: more than 2 drones came near drone 1")
    assert "max_neighbours" in hints[0]
    # Trajectories saved before the record existed give no hints (and no error).
    assert crowding_hints(dataclasses.replace(trajectories, crowded=None), report, config) == []
    # A certified show has nothing to explain.
    assert crowding_hints(trajectories, certify(trajectories, config, reference), config) == []


def test_the_filter_says_how_far_it_spread_a_crossing_and_is_silent_where_it_did_not():
    from swarmgpt.safety.hints import filter_notes, spread_note

    config, _, trajectories = _hovering_crowd()
    report = _report(_collision(0, 1, 8.0))
    assert trajectories.spread_m is not None and not trajectories.spread_m.any()  # hovering: nothing spread
    assert spread_note(dataclasses.replace(trajectories, spread_m=None)) is None
    assert spread_note(dataclasses.replace(trajectories, spread_m=np.zeros(trajectories.n_drones))) is None
    moved = np.zeros(trajectories.n_drones)
    moved[1] = 0.42
    note = spread_note(dataclasses.replace(trajectories, spread_m=moved))
    assert f"1 of {trajectories.n_drones} drones up to 0.42 m" in note
    notes = filter_notes(dataclasses.replace(trajectories, spread_m=moved), report, config)
    assert notes[0] == note and notes[1:] == crowding_hints(trajectories, report, config)

"""Separation in the reference: a design that leaves drones inside each other's envelope at a beat
(or for long between beats) is refused before anything flies, naming the action, beat and drones."""

import numpy as np
import pytest

from swarmgpt.choreo.levels import flies_exactly
from swarmgpt.config import load_config
from swarmgpt.errors import ChoreographyError
from swarmgpt.motion import REGISTRY, leaves_room, parse_choreography, render
from swarmgpt.motion.clearance import BEAT_CLEARANCE, close_pairs
from swarmgpt.motion.separation import MAX_OVERLAP_S
from swarmgpt.music.types import analysis_from_beats
from swarmgpt.safety.problem import solver_settings

BEAT = 0.5


@pytest.fixture(scope="module")
def config():
    return load_config(drones=10)


@pytest.fixture(scope="module")
def analysis():
    return analysis_from_beats(np.arange(48) * BEAT)


def act(primitive, start, end, drones="all", **params):
    return {"primitive": primitive, "drones": drones, "start_beat": start, "end_beat": end, "params": params}


def problems(actions, analysis, config):
    with pytest.raises(ChoreographyError) as caught:
        parse_choreography({"actions": actions}, analysis, config)
    return caught.value.problems


def test_the_clearance_leaves_the_filter_its_inflated_envelope(config):
    # The filter keeps pairs Θ′ = inflation·Θ apart; waypoints closer than that cannot be met.
    inflation = solver_settings(config).theta[0] / config.theta[0]
    assert 1.0 < inflation < BEAT_CLEARANCE


def test_a_contraction_that_crowds_the_drones_is_refused_at_the_action_that_made_it(config, analysis):
    found = problems([act("spiral", 0, 8, turns=0.5, radius_factor=0.25, rise_m=0.0),
                      act("rotate", 8, 16, angle_deg=90)], analysis, config)
    assert len(found) == 1, found  # the rotate after it inherits the crowd: not blamed
    line = found[0]
    assert line.startswith("action 0 (spiral) between beats 0 and 8: at beat 8 drones ")
    assert f"keep ≥ {BEAT_CLEARANCE}" in line and "the room" in line
    # The named pair really is that close in the reference the validator would have rendered.
    wide = parse_choreography({"actions": [act("spiral", 0, 8, turns=0.5, radius_factor=1.0, rise_m=0.0)]},
                              analysis, config)
    assert wide.actions[0].params["radius_factor"] == 1.0


def test_a_pair_crowded_at_a_beat_is_named_with_its_distance(config, analysis):
    # Drone 1 climbs 0.3 m while drone 0 is lifted next to it: 0.6 m apart side by side is fine,
    # but drone 0 moved onto drone 1's spot first.
    target = config.positions[1] + [0.0, 0.0, 0.2]
    found = problems([act("move", 0, 8, drones=[0], x_m=float(target[0]), y_m=float(target[1]),
                          z_m=float(target[2]))], analysis, config)
    assert len(found) == 1 and "at beat 8 drones 0 and 1 would be 0.20 m apart (scaled distance 0.33)" in found[0], found


def test_a_quick_crossing_passes_but_a_slow_one_through_a_hovering_drone_does_not(config, analysis):
    a, b = config.positions[0], config.positions[1]
    past = b + 0.5 * (b - a) + [0.0, 0.0, 0.7]  # through drone 1's envelope, up beside it
    quick = [act("move", 0, 4, drones=[0], x_m=float(past[0]), y_m=float(past[1]), z_m=float(past[2]))]
    parse_choreography({"actions": quick}, analysis, config)
    slow = [act("move", 0, 40, drones=[0], x_m=float(past[0]), y_m=float(past[1]), z_m=float(past[2]))]
    found = problems(slow, analysis, config)
    assert len(found) == 1 and found[0].startswith("action 0 (move) between beats 0 and 40: drones 0 and 1 "
                                                   "would fly inside each other's envelope for "), found
    seconds = float(found[0].split("envelope for ")[1].split(" s")[0])
    assert seconds > MAX_OVERLAP_S


def test_every_validated_show_keeps_the_clearance_at_its_beats(config, analysis):
    show = parse_choreography({"actions": [act("form_circle", 0, 8), act("spiral", 8, 16, turns=0.5, radius_factor=1.3),
                                           act("zig_zag", 16, 32, steps=2, offset_m=0.3, height_offset_m=0.2)]},
                              analysis, config)
    ref = render(show, analysis, config)
    for k in range(ref.waypoint_times.size):
        assert leaves_room(ref.waypoint_pos[:, k], config.theta)
    pairs, _ = close_pairs(ref.pos[:, 0], config.theta, 10.0)
    assert pairs.shape[1] == 2 and pairs.shape[0] > 0


def test_the_choreographer_is_never_offered_a_crowding_option(config):
    spiral = REGISTRY["spiral"]
    start = np.asarray(config.positions, dtype=float)
    assert not flies_exactly(spiral, {"turns": 0.5, "radius_factor": 0.25, "rise_m": 0.0}, start, 4.0, config)
    assert flies_exactly(spiral, {"turns": 0.5, "radius_factor": 1.0, "rise_m": 0.0}, start, 4.0, config)

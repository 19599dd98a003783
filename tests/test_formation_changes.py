"""Formation changes people design: from any registry formation to any other, with the take-off
before and the landing after, filtered and certified (issue #11: crossings people design)."""

import itertools

import numpy as np
import pytest

from swarmgpt.config import load_config
from swarmgpt.motion import REGISTRY, ground_to_ground, parse_choreography, render
from swarmgpt.music.types import analysis_from_beats
from swarmgpt.safety import certify, filter_reference

#: Every formation that takes a whole swarm, with parameters that fit the grown arena.
SHAPES = {"form_circle": {"height_m": 1.2}, "form_star": {"height_m": 1.2}, "form_cone": {"height_m": 0.5},
          "form_line": {"height_m": 1.5}, "form_grid": {"height_m": 1.0}, "form_layers": {"layers": 2},
          "form_sphere": {"height_m": 1.5}}


def test_every_whole_swarm_formation_is_covered():
    assert set(SHAPES) == {name for name, p in REGISTRY.items()
                           if p.kind == "formation" and name != "form_points"}


@pytest.fixture(scope="module")
def swarm():
    return load_config(drones=10), analysis_from_beats(np.arange(40) * 0.5, duration=20.0)


@pytest.mark.slow  # 42 flights of ~1 s each
@pytest.mark.parametrize("first, second", list(itertools.permutations(SHAPES, 2)))
def test_a_change_between_two_formations_is_certified(first, second, swarm):
    config, analysis = swarm
    choreography = parse_choreography({"actions": [
        {"primitive": first, "drones": "all", "start_beat": 0, "end_beat": 12, "params": SHAPES[first]},
        {"primitive": second, "drones": "all", "start_beat": 12, "end_beat": 24, "params": SHAPES[second]},
        {"primitive": "hold", "drones": "all", "start_beat": 24, "end_beat": 39, "params": {}}]},
        analysis, config)
    reference = ground_to_ground(render(choreography, analysis, config), config)
    report = certify(filter_reference(reference, config), config, reference)
    assert report.certified, [v.message for v in report.violations]


@pytest.mark.slow  # one 50-drone flight, ~20 s
def test_formations_too_big_at_the_default_spacing_are_drawn_tighter_and_certified():
    # At 0.6 m a 50-drone circle is 9.6 m across and a star about as wide: more than the grown
    # 7.2 m arena. Without a size of their own they are drawn tighter, never inside the clearance.
    config = load_config(drones=50)
    analysis = analysis_from_beats(np.arange(40) * 0.5, duration=20.0)
    choreography = parse_choreography({"actions": [
        {"primitive": "form_circle", "drones": "all", "start_beat": 0, "end_beat": 12, "params": {"height_m": 1.2}},
        {"primitive": "form_star", "drones": "all", "start_beat": 12, "end_beat": 24, "params": {"height_m": 1.2}},
        {"primitive": "form_grid", "drones": "all", "start_beat": 24, "end_beat": 36, "params": {"height_m": 1.0}}]},
        analysis, config)
    reference = render(choreography, analysis, config)
    circle = reference.waypoint_pos[:, 1]
    width = np.ptp(circle[:, 0])
    assert width <= config.flight_arena.hi[0] - config.flight_arena.lo[0]
    assert width < 9.0  # drawn tighter than at 0.6 m (9.56 m across)
    flight = ground_to_ground(reference, config)
    report = certify(filter_reference(flight, config), config, flight)
    assert report.certified, [v.message for v in report.violations]

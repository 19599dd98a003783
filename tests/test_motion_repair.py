"""The motion stage's repair of a failed certificate: more beats for the action behind it."""

import numpy as np
import pytest

from swarmgpt.config import load_config
from swarmgpt.motion import parse_choreography, repair
from swarmgpt.music.types import analysis_from_beats
from swarmgpt.safety.types import Violation

BEAT = 0.5


@pytest.fixture(scope="module")
def config():
    return load_config(drones=8)


@pytest.fixture(scope="module")
def analysis():
    return analysis_from_beats(np.arange(48) * BEAT, duration=24.0)


def act(primitive, start, end, **params):
    return {"primitive": primitive, "drones": "all", "start_beat": start, "end_beat": end, "params": params}


@pytest.fixture(scope="module")
def choreography(analysis, config):
    return parse_choreography({"actions": [
        act("form_circle", 0, 8, height_m=1.2), act("form_grid", 8, 12, height_m=1.8),
        act("rotate", 12, 32, angle_deg=90), act("hold", 32, 47)]}, analysis, config)


def test_a_late_formation_change_gets_more_beats_taken_from_the_next_action(choreography, analysis, config):
    late = Violation("waypoint", (3,), 6.0, 6.0, 0.9, 0.1, "drone 3 misses beat 12 by 0.900 m")
    fixed = repair(choreography, [late], analysis, config)
    assert fixed is not None
    grid, turn = fixed.choreography.actions[1], fixed.choreography.actions[2]
    # 0.9 m at half the top speed: 1.04 s, 3 beats of 0.5 s.
    assert (grid.start_beat, grid.end_beat) == (8, 15) and (turn.start_beat, turn.end_beat) == (15, 32)
    assert turn.params == choreography.actions[2].params  # nothing else of the design changes
    assert fixed.notes == ("the form_grid change ending at beat 12 got 3 more beats (now beats 8-15): "
                           "drone 3 missed it by up to 0.90 m",)


def test_a_collision_eases_the_move_it_happened_in(choreography, analysis, config):
    close = Violation("collision", (1, 2), 9.0, 9.5, 0.7, 1.0, "drones 1 and 2 ...")
    fixed = repair(choreography, [close], analysis, config)
    turn, rest = fixed.choreography.actions[2], fixed.choreography.actions[3]
    # Half its length (10 beats) would leave the hold too short (5 < 8 beats): it gets 5.
    assert (turn.start_beat, turn.end_beat) == (12, 37) and rest.start_beat == 37
    assert "scaled distance 0.70" in fixed.notes[0]


def test_nothing_to_repair_says_so(choreography, analysis, config):
    take_off = Violation("collision", (1, 2), -2.0, -1.5, 0.9, 1.0, "during take-off")
    assert repair(choreography, [take_off], analysis, config) is None
    # The last action cannot grow past the song's last beat.
    end = Violation("waypoint", (0,), 23.5, 23.5, 3.0, 0.1, "drone 0 misses beat 47")
    assert repair(choreography, [end], analysis, config) is None

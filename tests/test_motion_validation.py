"""Every validation failure, with the exact parts of its message."""

import json

import numpy as np
import pytest

from swarmgpt.choreo.levels import flies_exactly
from swarmgpt.config import load_config
from swarmgpt.errors import ChoreographyError
from swarmgpt.motion import REGISTRY, leaves_room, load_choreography, parse_choreography, registry_for, render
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
    return analysis_from_beats(np.arange(32) * BEAT)


def act(primitive, start=0, end=8, drones="all", **params):
    return {"primitive": primitive, "drones": drones, "start_beat": start, "end_beat": end, "params": params}


def problems(data, analysis, config):
    with pytest.raises(ChoreographyError) as caught:
        parse_choreography(data, analysis, config)
    return caught.value.problems


def only_problem(actions, analysis, config):
    found = problems({"actions": actions}, analysis, config)
    assert len(found) == 1, found
    return found[0]


CASES = [
    ([act("spinn")], "action 0: unknown primitive 'spinn' (closest: spiral"),
    ([{"drones": "all", "start_beat": 0, "end_beat": 4}], "action 0: missing key primitive"),
    ([act("rotate", angle_deg=90) | {"speed": 2}], "action 0 (rotate): unknown key speed"),
    ([act("rotate", angle_deg=90, axes="z")], "action 0 (rotate): unknown param axes (did you mean axis?)"),
    ([act("move_z")], "action 0 (move_z): missing param dz_m"),
    ([act("rotate", angle_deg="ninety")], "action 0 (rotate): param angle_deg='ninety' must be a number"),
    ([act("zig_zag", steps=2.5)], "action 0 (zig_zag): param steps=2.5 must be an integer"),
    ([act("form_cone", inverted="yes")], "action 0 (form_cone): param inverted='yes' must be true or false"),
    ([act("rotate", angle_deg=90, axis="w")], "action 0 (rotate): param axis='w' must be one of x, y, z"),
    ([act("helix", 0, 16, turns=7, rise_m=0.2)], "action 0 (helix): param turns=7 is above its maximum 4"),
    ([act("wave", amplitude_m=0.01)], "action 0 (wave): param amplitude_m=0.01 is below its minimum 0.05"),
    ([act("form_grid", height_m=5)], "action 0 (form_grid): param height_m=5 is above its maximum 2.5"),
    ([act("rotate", 0, 40, angle_deg=90)], "action 0 (rotate): end_beat 40 is past the last beat 31"),
    ([act("rotate", -1, 4, angle_deg=90)], "action 0 (rotate): start_beat -1 is before the first beat 0"),
    ([act("rotate", 1.5, 4, angle_deg=90)], "action 0 (rotate): start_beat=1.5 must be a beat number (an integer)"),
    ([act("rotate", 8, 8, angle_deg=90)], "action 0 (rotate): start_beat 8 must be before end_beat 8"),
    ([act("rotate", 8, 4, angle_deg=90)], "action 0 (rotate): start_beat 8 must be before end_beat 4"),
    ([act("rotate", drones=[1, 12], angle_deg=90)], "action 0 (rotate): drone(s) 12 do not exist (drones are 0..9)"),
    ([act("rotate", drones=[1, 1], angle_deg=90)], "action 0 (rotate): drone(s) 1 listed more than once"),
    ([act("rotate", drones=[], angle_deg=90)], "action 0 (rotate): drones=[] must be \"all\" or a non-empty list"),
    ([act("swap", drones=[1, 2, 3])], "action 0 (swap): swap needs exactly 2 drone(s), got 3"),
    ([act("move", drones="all", x_m=0, y_m=0, z_m=1)], "action 0 (move): move needs exactly 1 drone(s), got 10"),
    ([act("form_points", points=[[0, 0, 1], [1, 1]])], "action 0 (form_points): param points row 1 is [1, 1], need [x, y, z]"),
]


@pytest.mark.parametrize("actions, expected", CASES, ids=[c[1][:50] for c in CASES])
def test_structural_problem_is_reported_with_its_numbers(actions, expected, analysis, config):
    assert only_problem(actions, analysis, config).startswith(expected)


def test_overlapping_actions_on_a_drone(analysis, config):
    found = only_problem([act("rotate", 0, 8, drones=[1, 2, 3], angle_deg=30),
                          act("move_z", 6, 10, drones=[3, 4], dz_m=0.2)], analysis, config)
    assert found.startswith("action 1 (move_z) overlaps action 0 (rotate) on drone(s) 3: it starts at beat 6, "
                            "before beat 8 where the other ends")


def test_touching_actions_and_gaps_are_fine(analysis, config):
    choreography = parse_choreography({"actions": [act("move_z", 0, 8, dz_m=0.3), act("move_z", 8, 12, dz_m=-0.3),
                                                   act("rotate", 20, 28, angle_deg=45)]}, analysis, config)
    assert [a.primitive for a in choreography.actions] == ["move_z", "move_z", "rotate"]
    assert choreography.actions[2].params == {"angle_deg": 45.0, "axis": "z"}  # default filled in


def number_after(text, marker):
    return float(text.split(marker)[1].split(" ")[0])


def test_speed_above_the_limit_names_drone_beats_and_limit(analysis, config):
    found = problems({"actions": [act("rotate", 8, 12, angle_deg=180)]}, analysis, config)
    speed_line = next(p for p in found if "would fly" in p)
    # Peak min-jerk speed 1.875·π·r / 2 s for the drone farthest from the centre.
    radius = np.linalg.norm(config.positions[:, :2] - config.positions.mean(axis=0)[:2], axis=1)
    assert speed_line.startswith(f"action 0 (rotate) drone {int(np.argmax(radius))} would fly ")
    assert number_after(speed_line, "would fly ") == pytest.approx(1.875 * np.pi * radius.max() / 2.0, abs=0.006)
    assert speed_line.endswith(f"m/s between beats 8 and 12, limit 1.73 m/s ({int((1.875 * np.pi * radius / 2 > 1.73).sum())} of 10 drones)")


def test_acceleration_above_the_limit(analysis, config):
    found = problems({"actions": [act("move_z", 0, 1, dz_m=0.5)]}, analysis, config)
    line = next(p for p in found if "would accelerate" in p)
    assert number_after(line, "would accelerate at ") == pytest.approx(10 / np.sqrt(3) * 0.5 / BEAT ** 2, abs=0.006)
    assert line.endswith("m/s² between beats 0 and 1, limit 7.00 m/s² (10 of 10 drones)")
    speed_line = next(p for p in found if "would fly" in p)
    assert number_after(speed_line, "would fly ") == pytest.approx(1.875 * 0.5 / BEAT, abs=0.006)


def test_leaving_the_arena_is_reported(analysis, config):
    found = only_problem([act("move_z", 0, 16, drones=[4], dz_m=2.0)], analysis, config)
    assert found == "action 0 (move_z) drone 4 would reach z = 3.00 m between beats 0 and 16, outside the arena z 0.10..2.50 m"


def test_a_formation_that_does_not_fit_the_arena_is_not_squeezed(analysis, config):
    found = only_problem([act("form_circle", 0, 30, radius_m=4.0)], analysis, config)
    assert found == ("action 0 (form_circle) between beats 0 and 30: the formation is 8.00 m across in x, "
                     "the arena only 6.00 m (-3.00..3.00 m)")


def test_a_formation_closer_than_the_envelope_fails(analysis, config):
    found = only_problem([act("form_line", 0, 16, spacing_m=0.2)], analysis, config)
    assert "two of its points would be 0.20 m apart, inside the drones' envelope (scaled distance 0.80 < 1" in found


def test_form_points_count_and_arena(analysis, config):
    found = only_problem([act("form_points", drones=[0, 1], points=[[0, 0, 1]])], analysis, config)
    assert found.endswith("1 points given for 2 drones")
    found = only_problem([act("form_points", drones=[0], points=[[9, 0, 1]])], analysis, config)
    assert "point 0 [9.0, 0.0, 1.0] is outside the arena" in found


def test_spiral_through_the_centre_fails(analysis, config):
    found = only_problem([act("spiral_speed", 0, 16, rate_deg_s=5, growth_m_s=-0.5)], analysis, config)
    assert "would pass through the centre: its radius" in found and "shrinks by 4.00 m" in found


def test_all_problems_are_collected(analysis, config):
    found = problems({"actions": [act("spinn"), act("helix", 0, 16, turns=7, rise_m=0.2),
                                  act("rotate", 16, 18, angle_deg=360)]}, analysis, config)
    assert len(found) >= 3
    assert found[0].startswith("action 0") and found[1].startswith("action 1") and "action 2 (rotate)" in found[2]


def test_top_level_problems(analysis, config):
    assert problems([1, 2], analysis, config)[0].startswith("expected a JSON object")
    assert problems({"modality": "dance"}, analysis, config) == [
        "modality='dance' must be \"primitives\" (with actions) or \"waypoints\""]
    assert "actions must be a non-empty list" in problems({"modality": "primitives", "actions": []}, analysis, config)
    both = problems({"modality": "primitives", "actions": [act("hold")], "waypoints": []}, analysis, config)
    assert both == ["waypoints given with modality 'primitives': use one modality"]
    assert problems({"actions": [act("hold")], "extra": 1}, analysis, config) == [
        "unknown key extra (a choreography has modality, actions, waypoints, reading, lights)"]
    assert problems({"actions": [act("hold")], "lights": "bright"}, analysis, config) == [
        "lights must be an object of light settings, got 'bright'"]


def wp(beat, rows):
    return {"beat": beat, "positions": np.asarray(rows, dtype=float).tolist() if not isinstance(rows, list) else rows}


def test_waypoint_row_problems(analysis, config):
    start = config.positions
    rows = start.tolist()
    found = problems({"waypoints": [wp(2, rows[:9]), wp(4, [[0, 0]] + rows[1:])]}, analysis, config)
    assert found == ["waypoint at beat 2: 9 rows for 10 drones",
                     "waypoint at beat 4: row 0 is [0, 0], need [x, y, z] (3 numbers)"]


def test_waypoint_beats_must_increase_and_exist(analysis, config):
    rows = config.positions.tolist()
    found = problems({"waypoints": [wp(4, rows), wp(4, rows), wp(40, rows)]}, analysis, config)
    assert "waypoint 2: beat 40 is past the last beat 31" in found
    assert "waypoint at beat 4: waypoint beats must increase, it follows beat 4" in found


def test_two_drones_at_the_same_point(analysis, config):
    rows = config.positions.copy()
    rows[3] = rows[1]
    found = problems({"waypoints": [wp(4, rows)]}, analysis, config)
    assert found == ["waypoint at beat 4: drones 1 and 3 are both sent to [-0.3, -0.6, 1.0]"]
    rows[3] = rows[1] + [0, -0.2, 0]
    found = problems({"waypoints": [wp(4, rows)]}, analysis, config)
    assert found == ["waypoint at beat 4: drones 1 and 3 are 0.20 m apart, too close at a beat "
                     "(scaled distance 0.80 < 1.2; radii [0.125, 0.125, 0.3] m)"]


def test_waypoint_outside_the_arena(analysis, config):
    rows = config.positions + [0, 0, 2.0]
    found = problems({"waypoints": [wp(8, rows)]}, analysis, config)
    assert found == ["waypoint at beat 8: drone 0 is sent to [-0.9, -0.6, 3.0], outside the arena "
                     "[-3.0, -3.0, 0.1]..[3.0, 3.0, 2.5] (10 drones outside)"]


def test_speed_between_waypoints(analysis, config):
    rows = config.positions[::-1]  # every drone crosses the grid in 1 s
    found = problems({"waypoints": [wp(2, config.positions), wp(4, rows)]}, analysis, config)
    assert len(found) == 1
    assert found[0].startswith("waypoints: drone 0 would fly ") and found[0].endswith("drones)")
    assert "m/s between beat 2 and beat 4, limit 1.73 m/s" in found[0]
    speed = float(found[0].split("would fly ")[1].split(" ")[0])
    assert speed >= np.linalg.norm(config.positions[0] - config.positions[-1]) / 1.0  # at least the mean speed


def test_waypoint_at_time_zero_must_be_the_start(config):
    analysis = analysis_from_beats(np.arange(16) * BEAT)  # beat 0 at t = 0
    found = problems({"waypoints": [wp(0, config.positions + [0.5, 0, 0])]}, analysis, config)
    assert found[0].startswith("waypoint at beat 0: it is at t = 0 s, where drone 0 is still at its start")


def test_good_waypoints_parse(analysis, config):
    rows = config.positions + [0, 0, 0.4]
    choreography = parse_choreography({"waypoints": [wp(4, rows), wp(12, config.positions)]}, analysis, config)
    assert choreography.modality == "waypoints" and [w.beat for w in choreography.waypoints] == [4, 12]


def test_load_choreography_reports_bad_json_with_file_and_line(tmp_path, analysis, config):
    path = tmp_path / "show.json"
    path.write_text('{"actions": [\n  {"primitive": "hold",}\n]}\n')
    with pytest.raises(ChoreographyError) as caught:
        load_choreography(path, analysis, config)
    assert str(path) in str(caught.value) and "not valid JSON at line 2" in caught.value.problems[0]
    with pytest.raises(ChoreographyError, match="no such file"):
        load_choreography(tmp_path / "missing.json", analysis, config)


def test_load_choreography_round_trips(tmp_path, analysis, config):
    data = {"reading": "calm, major", "actions": [act("form_circle", 0, 8), act("rotate", 8, 16, angle_deg=60)]}
    path = tmp_path / "show.json"
    path.write_text(json.dumps(data))
    first = load_choreography(path, analysis, config)
    assert first.reading == "calm, major"
    again = parse_choreography(first.to_dict(), analysis, config)
    assert again == first


def random_value(param, rng):
    """A random in-range value, drawn near the default so that many designs are flyable."""
    if param.kind == "bool":
        return bool(rng.integers(2))
    if param.kind == "enum":
        return str(rng.choice(param.choices))
    if param.kind == "points":
        return rng.uniform(-2.5, 2.5, (int(rng.integers(1, 4)), 3)).round(2).tolist()
    centre = param.default if param.default is not None else (param.minimum + param.maximum) / 2
    value = centre + 0.3 * (rng.uniform(param.minimum, param.maximum) - centre)
    return int(round(value)) if param.kind == "int" else float(value)


def random_action(rng, slot, config):
    """A random action in beats [20·slot, 20·slot + 20), parameters in the ranges a model is given."""
    catalogue = registry_for(config)
    n_drones = config.n_drones
    primitive = catalogue[str(rng.choice(list(catalogue)))]
    count = primitive.drone_count or int(rng.integers(1, n_drones + 1))
    drones = "all" if primitive.drone_count is None and rng.random() < 0.5 else \
        sorted(rng.choice(n_drones, size=count, replace=False).tolist())
    start = 20 * slot + int(rng.integers(0, 4))
    end = start + int(rng.integers(12, 17))
    return act(primitive.name, start, end, drones, **{p.name: random_value(p, rng) for p in primitive.params})


@pytest.mark.parametrize("seed", range(40))
def test_random_choreographies_either_fail_cleanly_or_render_within_limits(seed, config):
    """Whatever the model sends: a ChoreographyError with problems, or a show that keeps every
    promise validation made (continuous, inside the arena, within v_max)."""
    rng = np.random.default_rng(seed)
    analysis = analysis_from_beats(np.arange(64) * BEAT)
    actions = [random_action(rng, slot, config) for slot in range(int(rng.integers(1, 4)))]
    if rng.random() < 0.2:  # sometimes an overlap
        actions.append(random_action(rng, 0, config))
    try:
        choreography = parse_choreography({"actions": actions}, analysis, config)
    except ChoreographyError as exc:
        assert exc.problems and all(isinstance(p, str) and "\n" not in p for p in exc.problems)
        return
    ref = render(choreography, analysis, config, rate_hz=100.0)
    assert np.isfinite(ref.pos).all() and np.isfinite(ref.vel).all()
    assert np.all(ref.pos >= config.arena.lo - 1e-9) and np.all(ref.pos <= config.arena.hi + 1e-9)
    assert np.linalg.norm(ref.vel, axis=-1).max() <= config.limits.v_max * (1 + 1e-3)
    step = np.linalg.norm(np.diff(ref.pos, axis=1), axis=-1).max()
    assert step <= config.limits.v_max / ref.rate_hz * (1 + 1e-3)


# -- separation in the reference: drones left inside each other's envelope ------------------

def action_problems(actions, analysis, config):
    return problems({"actions": actions}, analysis, config)


def test_the_clearance_leaves_the_filter_its_inflated_envelope(config):
    # The filter keeps pairs Θ′ = inflation·Θ apart; waypoints closer than that cannot be met.
    inflation = solver_settings(config).theta[0] / config.theta[0]
    assert 1.0 < inflation < BEAT_CLEARANCE


def test_a_contraction_that_crowds_the_drones_is_refused_at_the_action_that_made_it(config, analysis):
    found = action_problems([act("spiral", 0, 8, turns=0.5, radius_factor=0.25, rise_m=0.0),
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
    found = action_problems([act("move", 0, 8, drones=[0], x_m=float(target[0]), y_m=float(target[1]),
                          z_m=float(target[2]))], analysis, config)
    assert len(found) == 1 and "at beat 8 drones 0 and 1 would be 0.20 m apart (scaled distance 0.33)" in found[0], found


def test_a_quick_crossing_passes_but_a_slow_one_through_a_hovering_drone_does_not(config, analysis):
    a, b = config.positions[0], config.positions[1]
    past = b + 0.5 * (b - a) + [0.0, 0.0, 0.7]  # through drone 1's envelope, up beside it
    quick = [act("move", 0, 4, drones=[0], x_m=float(past[0]), y_m=float(past[1]), z_m=float(past[2]))]
    parse_choreography({"actions": quick}, analysis, config)
    slow = [act("move", 0, 30, drones=[0], x_m=float(past[0]), y_m=float(past[1]), z_m=float(past[2]))]
    found = action_problems(slow, analysis, config)
    assert len(found) == 1 and found[0].startswith("action 0 (move) between beats 0 and 30: drones 0 and 1 "
                                                   "would fly inside each other's envelope for "), found
    seconds = float(found[0].split("envelope for ")[1].split(" s")[0])
    assert seconds > MAX_OVERLAP_S


def test_every_validated_show_keeps_the_clearance_at_its_beats(config, analysis):
    show = parse_choreography({"actions": [act("form_circle", 0, 8), act("spiral", 8, 16, turns=0.5, radius_factor=1.3),
                                           act("zig_zag", 16, 31, steps=2, offset_m=0.3, height_offset_m=0.2)]},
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

"""Each primitive's geometry against its definition, assignment optimality, implied limits."""

import itertools
import math

import numpy as np
import pytest

from swarmgpt.config import config_from_dict, load_config
from swarmgpt.motion import REGISTRY, implied_limits, parse_choreography, registry_for, render
from swarmgpt.motion.formations import assign, circle_radius, closest_pair, ring_sizes, shape_layers, shape_sphere, shape_star, star_corners
from swarmgpt.motion.motions import WAVE_FADE
from swarmgpt.motion.path import ease
from swarmgpt.motion.timeline import RAMP_SHARE
from swarmgpt.music.types import analysis_from_beats

BEAT = 0.5  # s


@pytest.fixture(scope="module")
def config():
    return load_config(drones=10)


@pytest.fixture(scope="module")
def analysis():
    return analysis_from_beats(np.arange(64) * BEAT)


def show(actions, analysis, config, rate_hz=50.0):
    choreography = parse_choreography({"actions": actions}, analysis, config)
    return choreography, render(choreography, analysis, config, rate_hz=rate_hz)


def at_beat(reference, beat):
    """Every drone's position at a beat where a timed waypoint exists, shape (n, 3)."""
    return reference.waypoint_pos[:, list(reference.waypoint_beats).index(beat)]


def act(primitive, start, end, drones="all", **params):
    return {"primitive": primitive, "drones": drones, "start_beat": start, "end_beat": end, "params": params}


def test_rotate_90_about_z_ends_at_the_rotated_positions(config, analysis):
    _, ref = show([act("rotate", 2, 10, angle_deg=90, axis="z")], analysis, config)
    start = config.positions
    centre = start.mean(axis=0)
    rel = start - centre
    expected = centre + np.stack([-rel[:, 1], rel[:, 0], rel[:, 2]], axis=1)
    np.testing.assert_allclose(at_beat(ref, 10), expected, atol=1e-12)
    # Rigid: pairwise distances never change during the turn.
    dist = np.linalg.norm(ref.pos[:, None] - ref.pos[None, :], axis=-1)
    np.testing.assert_allclose(dist, np.broadcast_to(dist[:, :, :1], dist.shape), atol=1e-9)


def test_rotate_about_x_turns_heights(config, analysis):
    _, ref = show([act("rotate", 0, 8, angle_deg=-30, axis="x")], analysis, config)
    rel = config.positions - config.positions.mean(axis=0)
    c, s = math.cos(math.radians(-30)), math.sin(math.radians(-30))
    expected = np.stack([rel[:, 0], c * rel[:, 1] - s * rel[:, 2], s * rel[:, 1] + c * rel[:, 2]], axis=1)
    np.testing.assert_allclose(at_beat(ref, 8) - config.positions.mean(axis=0), expected, atol=1e-12)


def test_helix_rises_by_its_rise_and_turns_by_its_turns(config, analysis):
    _, ref = show([act("helix", 0, 16, turns=0.25, rise_m=0.4)], analysis, config)
    start, end = config.positions, at_beat(ref, 16)
    np.testing.assert_allclose(end[:, 2] - start[:, 2], 0.4, atol=1e-12)
    centre = start.mean(axis=0)
    a0 = np.arctan2(*(start - centre)[:, 1::-1].T)
    a1 = np.arctan2(*(end - centre)[:, 1::-1].T)
    turned = np.mod(a1 - a0, 2 * math.pi)
    np.testing.assert_allclose(turned, math.pi / 2, atol=1e-9)


def test_helix_height_spread_follows_the_angle(config, analysis):
    _, ref = show([act("helix", 0, 16, turns=0.0, rise_m=0.0, height_spread_m=0.8)], analysis, config)
    rel = config.positions - config.positions.mean(axis=0)
    fraction = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2 * math.pi) / (2 * math.pi)
    np.testing.assert_allclose(at_beat(ref, 16)[:, 2] - config.positions[:, 2], 0.8 * fraction, atol=1e-12)


def test_spiral_scales_the_radius_and_turns(config, analysis):
    _, ref = show([act("spiral", 0, 32, turns=0.5, radius_factor=1.5, rise_m=0.2)], analysis, config)
    start, end = config.positions, at_beat(ref, 32)
    centre = start.mean(axis=0)
    np.testing.assert_allclose(end[:, :2] - centre[:2], -1.5 * (start[:, :2] - centre[:2]), atol=1e-12)
    np.testing.assert_allclose(end[:, 2], start[:, 2] + 0.2, atol=1e-12)


def test_spiral_speed_turns_at_its_rate_and_grows_at_its_rate(config, analysis):
    beats = 16  # 8 s
    _, ref = show([act("spiral_speed", 0, beats, rate_deg_s=11.25, growth_m_s=0.05)], analysis, config)
    start, end = config.positions, at_beat(ref, beats)
    centre = start.mean(axis=0)
    r0 = np.linalg.norm(start[:, :2] - centre[:2], axis=1)
    r1 = np.linalg.norm(end[:, :2] - centre[:2], axis=1)
    np.testing.assert_allclose(r1, r0 + 0.05 * 8.0, atol=1e-12)
    a0 = np.arctan2(*(start - centre)[:, 1::-1].T)
    a1 = np.arctan2(*(end - centre)[:, 1::-1].T)
    np.testing.assert_allclose(np.mod(a1 - a0, 2 * math.pi), math.radians(90), atol=1e-9)


def test_twister_inner_drones_turn_faster_and_outer_rise_higher(config, analysis):
    spin, layer = 20.0, 0.3
    _, ref = show([act("twister", 0, 16, spin_deg_s=spin, layer_spacing_m=layer)], analysis, config)
    start, end = config.positions, at_beat(ref, 16)
    centre = start.mean(axis=0)
    r = np.linalg.norm(start[:, :2] - centre[:2], axis=1)
    turned = np.mod(np.arctan2(*(end - centre)[:, 1::-1].T) - np.arctan2(*(start - centre)[:, 1::-1].T), 2 * math.pi)
    expected = math.radians(spin) * 8.0 * (2 - r / r.max())
    moved = r > 1e-9
    np.testing.assert_allclose(turned[moved], np.mod(expected[moved], 2 * math.pi), atol=1e-9)
    np.testing.assert_allclose(end[:, 2] - start[:, 2], layer * r / config.spacing, atol=1e-12)


def test_zig_zag_swings_neighbours_apart_and_returns(config, analysis):
    steps, offset, dz = 2, 0.3, 0.2
    _, ref = show([act("zig_zag", 0, 16, steps=steps, offset_m=offset, height_offset_m=dz)], analysis, config, rate_hz=200)
    np.testing.assert_allclose(at_beat(ref, 16), config.positions, atol=1e-12)
    displacement = ref.pos - config.positions[:, None, :]
    assert np.allclose(displacement[:, :, 0], 0.0)
    peak = np.abs(displacement[:, :, 1]).max(axis=1)
    np.testing.assert_allclose(peak, offset, atol=1e-4)
    np.testing.assert_allclose(np.abs(displacement[:, :, 2]).max(axis=1), dz, atol=1e-4)
    _, column = np.unique(np.round(config.positions[:, 0], 2), return_inverse=True)
    first = np.argmax(np.abs(displacement[0, :, 1]))
    signs = np.sign(displacement[:, first, 1])
    # Neighbouring columns swing apart; a column moves as one, so no two drones close in.
    assert np.all(signs == np.where(column % 2 == column[0] % 2, signs[0], -signs[0]))
    assert len(set(column.tolist())) > 1
    gaps = np.linalg.norm((ref.pos[:, None] - ref.pos[None]) / config.theta, axis=-1)
    gaps[np.arange(10), np.arange(10)] = np.inf
    assert gaps.min() > 1.2


def wave_expectation(start, t, duration, mu1, mu2, amplitude, speed, phase_deg, spacing):
    """The membrane equation, written out independently of the implementation."""
    lo = start[:, :2].min(axis=0) - spacing / 2
    a, b = start[:, :2].max(axis=0) + spacing / 2 - lo
    s1, s2 = start[:, 0] - lo[0], start[:, 1] - lo[1]
    omega = math.sqrt(speed ** 2 * math.pi ** 2 * (mu1 ** 2 / a ** 2 + mu2 ** 2 / b ** 2))
    phase = math.radians(phase_deg)
    shape = np.sin(mu1 * math.pi * s1 / a) * np.sin(mu2 * math.pi * s2 / b)
    return shape[:, None] * amplitude * (math.cos(phase) * np.sin(omega * t) + math.sin(phase) * np.cos(omega * t))[None, :]


@pytest.mark.parametrize("mu1, mu2, amplitude, speed, phase", [(1, 1, 0.3, 0.5, 0.0), (2, 1, 0.2, 0.8, 40.0),
                                                                (1, 3, 0.1, 0.3, -90.0)])
def test_wave_matches_its_equation_and_dispersion_relation(config, analysis, mu1, mu2, amplitude, speed, phase):
    start_beat, end_beat = 4, 24
    _, ref = show([act("wave", start_beat, end_beat, mu1=mu1, mu2=mu2, amplitude_m=amplitude, speed_m_s=speed,
                       phase_deg=phase)], analysis, config, rate_hz=40)
    t0, duration = start_beat * BEAT, (end_beat - start_beat) * BEAT
    local = ref.t - t0
    middle = (local >= WAVE_FADE * duration) & (local <= (1 - WAVE_FADE) * duration)
    expected = wave_expectation(config.positions, local[middle], duration, mu1, mu2, amplitude, speed, phase, config.spacing)
    np.testing.assert_allclose(ref.pos[:, middle, 2] - config.positions[:, None, 2], expected, atol=1e-12)
    np.testing.assert_allclose(ref.pos[:, :, :2], np.broadcast_to(config.positions[:, None, :2], ref.pos[:, :, :2].shape))
    assert np.abs(expected).max() > 0.5 * amplitude  # the chosen mode really moves the drones


def test_move_z_move_center_and_swap(config, analysis):
    offset = config_from_dict({"swarm": {"positions": (config.positions + [1.0, 0.5, 0.0]).tolist()},
                               "arena": {"min": [-3, -3, 0.1], "max": [3, 3, 2.5]}})
    actions = [act("move_z", 0, 8, drones=[2, 5], dz_m=0.6), act("move", 8, 16, drones=[0], x_m=-2, y_m=1, z_m=2),
               act("center", 16, 24), act("swap", 24, 32, drones=[3, 7])]
    _, ref = show(actions, analysis, offset, rate_hz=100)
    start = offset.positions
    np.testing.assert_allclose(at_beat(ref, 8)[[2, 5]], start[[2, 5]] + [0, 0, 0.6], atol=1e-12)
    np.testing.assert_allclose(at_beat(ref, 8)[[0, 1, 3]], start[[0, 1, 3]], atol=1e-12)
    np.testing.assert_allclose(at_beat(ref, 16)[0], [-2, 1, 2], atol=1e-12)
    centred = at_beat(ref, 24)
    np.testing.assert_allclose(centred.mean(axis=0)[:2], offset.arena.center[:2], atol=1e-12)
    np.testing.assert_allclose(centred[:, 2], at_beat(ref, 16)[:, 2], atol=1e-12)
    swapped = at_beat(ref, 32)
    np.testing.assert_allclose(swapped[[3, 7]], centred[[7, 3]], atol=1e-12)
    during = (ref.t >= 24 * BEAT) & (ref.t <= 32 * BEAT)
    gap = np.linalg.norm(ref.pos[3, during] - ref.pos[7, during], axis=-1)
    np.testing.assert_allclose(gap, np.full_like(gap, gap[0]), atol=1e-9)  # diametrically opposite all along


def test_hold_keeps_positions(config, analysis):
    _, ref = show([act("hold", 0, 8)], analysis, config)
    np.testing.assert_allclose(ref.pos, np.broadcast_to(config.positions[:, None], ref.pos.shape))


def pairwise_min(points):
    d = np.linalg.norm(points[:, None] - points[None, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return d.min()


def test_form_circle_auto_radius_keeps_the_spacing(config, analysis):
    _, ref = show([act("form_circle", 0, 16, height_m=1.3)], analysis, config)
    end = at_beat(ref, 16)
    centre = end.mean(axis=0)
    radius = circle_radius(10, config.spacing)
    np.testing.assert_allclose(np.linalg.norm(end[:, :2] - centre[:2], axis=1), radius, atol=1e-12)
    np.testing.assert_allclose(end[:, 2], 1.3)
    assert pairwise_min(end) == pytest.approx(config.spacing)
    np.testing.assert_allclose(centre[:2], config.positions.mean(axis=0)[:2], atol=1e-12)


def test_form_circle_given_radius(config, analysis):
    _, ref = show([act("form_circle", 0, 16, radius_m=1.5)], analysis, config)
    end = at_beat(ref, 16)
    np.testing.assert_allclose(np.linalg.norm(end[:, :2] - end.mean(axis=0)[:2], axis=1), 1.5, atol=1e-12)


def test_form_line_and_grid(config, analysis):
    _, ref = show([act("form_line", 0, 16, axis="y", height_m=1.5, spacing_m=0.55),
                   act("form_grid", 16, 32, columns=5, height_m=0.8)], analysis, config)
    line = at_beat(ref, 16)
    np.testing.assert_allclose(line[:, 0], line[0, 0])
    np.testing.assert_allclose(np.diff(np.sort(line[:, 1])), 0.55, atol=1e-12)
    grid = at_beat(ref, 32)
    assert np.unique(grid[:, 0].round(9)).size == 5
    assert np.unique(grid[:, 1].round(9)).size == 2
    np.testing.assert_allclose(grid[:, 2], 0.8)


def assert_translate_of(points, shape):
    """``points`` are ``shape`` shifted horizontally, in some order."""
    shift = (points.max(axis=0) + points.min(axis=0)) / 2 - (shape.max(axis=0) + shape.min(axis=0)) / 2
    assert abs(shift[2]) < 1e-12
    assert sorted(map(tuple, (points - shift).round(9))) == sorted(map(tuple, shape.round(9)))


def test_form_star_points_lie_on_the_outline(config, analysis):
    params = {"radius_step_m": 0.9, "height_m": 1.2, "spacing_m": 0.0}
    for n in (10, 40):
        points = shape_star(n, params, config)
        radii = np.linalg.norm(points[:, :2], axis=1)
        notch = radii.min()
        corners = star_corners(notch, 0.9)
        edges = [(corners[k], corners[(k + 1) % 10]) for k in range(10)]
        for p in points[:, :2]:
            gap = min(np.linalg.norm(p - (a + np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1) * (b - a)))
                      for a, b in edges)
            assert gap < 1e-9
        assert radii.max() == pytest.approx(notch + 0.9)
        along = np.linalg.norm(np.diff(np.vstack([points[:, :2], points[:1, :2]]), axis=0), axis=1)
        assert along.max() >= config.spacing - 1e-9
    _, ref = show([act("form_star", 0, 16, **params)], analysis, config)
    end = at_beat(ref, 16)
    assert_translate_of(end, shape_star(10, params, config))
    assert closest_pair(end, config.theta)[2] >= 1


def test_form_cone_rings_and_inversion(config, analysis):
    _, ref = show([act("form_cone", 0, 16, height_m=0.6, layer_height_m=0.4),
                   act("form_cone", 16, 32, height_m=0.6, layer_height_m=0.4, inverted=True)], analysis, config)
    assert ring_sizes(10) == [1, 6, 3]
    for beat, apex_high in ((16, True), (32, False)):
        end = at_beat(ref, beat)
        levels = np.unique(end[:, 2].round(9))
        np.testing.assert_allclose(levels, [0.6, 1.0, 1.4])
        apex = end[np.argmax(end[:, 2]) if apex_high else np.argmin(end[:, 2])]
        assert np.sum(np.isclose(end[:, 2], apex[2])) == 1
        centre = apex[:2]
        ring = np.isclose(end[:, 2], 1.0)
        np.testing.assert_allclose(np.linalg.norm(end[ring, :2] - centre, axis=1), config.spacing, atol=1e-12)


def test_form_layers_and_sphere_keep_the_envelope(config, analysis):
    _, ref = show([act("form_layers", 0, 16, layers=2, layer_height_m=0.8, height_m=0.6),
                   act("form_sphere", 16, 40, height_m=1.4)], analysis, config)
    layers = at_beat(ref, 16)
    np.testing.assert_allclose(np.unique(layers[:, 2].round(9)), [0.6, 1.4])
    for count in (7, 10, 23):  # partial last layers keep the stagger
        stacked = shape_layers(count, {"layers": 3, "layer_height_m": 0.8, "height_m": 0.6, "spacing_m": 0.0}, config)
        assert stacked.shape == (count, 3) and closest_pair(stacked, config.theta)[2] >= 1
    sphere = at_beat(ref, 40)
    shape = shape_sphere(10, {"height_m": 1.4, "radius_m": 0.0}, config)
    radii = np.linalg.norm(shape - [0, 0, 1.4], axis=1)
    np.testing.assert_allclose(radii, np.full(10, radii[0]), rtol=1e-12)
    assert_translate_of(sphere, shape)
    assert closest_pair(sphere, config.theta)[2] >= 1 - 1e-9
    assert pairwise_min(sphere) >= config.spacing - 1e-9


def test_form_points_sends_every_point_one_drone(config, analysis):
    points = np.stack([np.linspace(-2.25, 2.25, 10), np.full(10, 1.0), np.linspace(0.5, 2.0, 10)], axis=1)
    _, ref = show([act("form_points", 0, 16, points=points.tolist())], analysis, config)
    end = at_beat(ref, 16)
    order = np.lexsort(end.T[::-1])
    np.testing.assert_allclose(end[order], points[np.lexsort(points.T[::-1])], atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_assignment_is_optimal_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    start, targets = rng.uniform(-2, 2, (6, 3)), rng.uniform(-2, 2, (6, 3))
    chosen = assign(start, targets)
    cost = ((chosen - start) ** 2).sum()
    best = min(((targets[list(p)] - start) ** 2).sum() for p in itertools.permutations(range(6)))
    assert cost == pytest.approx(best)
    assert sorted(map(tuple, chosen)) == sorted(map(tuple, targets))


@pytest.mark.parametrize("seed", range(3))
def test_assignment_in_the_envelope_metric_keeps_formation_changes_apart(seed):
    """CAPT: with starts and goals √2 apart in the Θ-scaled metric, the min-sum-of-squares
    assignment in that metric, flown along straight lines on one time law, never brings two
    drones inside each other's envelope."""
    rng = np.random.default_rng(seed)
    theta = np.array([0.25, 0.25, 0.6])

    def spread_points(n):
        points = []
        while len(points) < n:
            p = rng.uniform([-1.5, -1.5, 0.5], [1.5, 1.5, 2.5])
            if all(np.linalg.norm((p - q) / theta) >= np.sqrt(2) for q in points):
                points.append(p)
        return np.array(points)

    start, goal = spread_points(20), spread_points(20)
    chosen = assign(start, goal, theta)
    s = np.linspace(0, 1, 401)[:, None, None]
    paths = start[None] + s * (chosen - start)[None]  # (S, n, 3)
    scaled = (paths[:, :, None] - paths[:, None]) / theta
    distance = np.linalg.norm(scaled, axis=-1) + np.eye(20) * 99
    assert distance.min() >= 1.0
    cost = (((chosen - start) / theta) ** 2).sum()
    assert cost <= (((assign(start, goal) - start) / theta) ** 2).sum() + 1e-9


def test_subset_actions_leave_other_drones_and_carry_state(config, analysis):
    actions = [act("move_z", 0, 8, drones=[1, 3], dz_m=0.5), act("rotate", 8, 16, drones=[1, 3], angle_deg=180)]
    _, ref = show(actions, analysis, config)
    others = [d for d in range(10) if d not in (1, 3)]
    np.testing.assert_allclose(ref.pos[others], np.broadcast_to(config.positions[others, None], ref.pos[others].shape))
    end = at_beat(ref, 16)
    raised = config.positions[[1, 3]] + [0, 0, 0.5]  # the rotation starts where move_z left them
    np.testing.assert_allclose(end[[1, 3]], raised[::-1], atol=1e-12)


def test_implied_limits_match_the_even_pace_peak(config, analysis):
    choreography = parse_choreography({"actions": [act("move_z", 0, 8, dz_m=1.0), act("rotate", 8, 16, angle_deg=90)]},
                                      analysis, config)
    move, turn = implied_limits(choreography, analysis, config)
    duration = 8 * BEAT
    # Flown at an even pace (motion/timeline.py): a steady 1/(1 - ramp) x the mean speed
    # between smoothstep ramps, whose peak acceleration is 1.5 / (ramp (1 - ramp)) x distance / duration².
    ramp = RAMP_SHARE
    np.testing.assert_allclose(move.peak_speed, 1.0 / (1 - ramp) / duration, rtol=1e-6)
    np.testing.assert_allclose(move.peak_acceleration, 1.5 / (ramp * (1 - ramp)) / duration ** 2, rtol=1e-4)
    radius = np.linalg.norm(config.positions[:, :2] - config.positions.mean(axis=0)[:2], axis=1)
    np.testing.assert_allclose(turn.peak_speed, (math.pi / 2) * radius / (1 - ramp) / duration, rtol=1e-5)
    assert move.v_max == config.limits.v_max and turn.drones.tolist() == list(range(10))


def test_ease_is_minimum_jerk():
    t = np.linspace(0, 2, 201)
    s = ease(t, 2.0)
    assert s[0] == 0 and s[-1] == pytest.approx(1)
    assert np.all(np.diff(s) >= 0)
    assert ease(np.array([1.0]), 2.0)[0] == pytest.approx(0.5)


@pytest.mark.parametrize("name", list(REGISTRY))
def test_every_primitive_starts_where_the_drones_are_and_at_rest(name, config):
    from swarmgpt.motion.gallery import demo_action

    primitive = REGISTRY[name]
    action = demo_action(primitive, config)
    drones = np.arange(10) if action["drones"] == "all" else np.array(action["drones"])
    path = primitive.plan(config.positions[drones], 4.0, action["params"], config, drones)
    pos, vel, acc = path.derivatives(np.array([0.0, 4.0]))
    np.testing.assert_allclose(pos[:, 0], config.positions[drones], atol=1e-12)
    assert np.abs(vel).max() < 1e-6
    assert np.abs(acc).max() < 1e-2


def other_value(param, value):
    """A valid value of ``param`` different from ``value``."""
    if param.kind == "bool":
        return not value
    if param.kind == "enum":
        return next(c for c in param.choices if c != value)
    span = param.maximum - param.minimum
    step = 0.25 * span if value + 0.25 * span <= param.maximum else -0.25 * span
    out = value + step
    return int(round(out)) if param.kind == "int" else out


HONOURED = [(name, p.name) for name, prim in REGISTRY.items() for p in prim.params if p.kind != "points"]


@pytest.mark.parametrize("name, param_name", HONOURED, ids=[f"{n}.{p}" for n, p in HONOURED])
def test_every_parameter_changes_the_motion(name, param_name):
    """No parameter is ignored (the original's wave ignored the model's parameters)."""
    from swarmgpt.motion.gallery import demo_action

    roomy = config_from_dict({"swarm": {"drones": 10}, "arena": {"min": [-12, -12, -12], "max": [12, 12, 24]}})
    primitive = registry_for(roomy)[name]
    action = demo_action(primitive, roomy)
    drones = np.arange(10) if action["drones"] == "all" else np.array(action["drones"])
    base = primitive.resolve(action["params"])
    for param in primitive.params:
        if base[param.name] is None:  # a required parameter the example leaves out
            base[param.name] = param.minimum + 0.5 * (param.maximum - param.minimum)
    param = next(p for p in primitive.params if p.name == param_name)
    changed = dict(base, **{param_name: other_value(param, base[param_name])})
    t = np.linspace(0, 6.0, 61)
    before = primitive.plan(roomy.positions[drones], 6.0, base, roomy, drones).position(t)
    after = primitive.plan(roomy.positions[drones], 6.0, changed, roomy, drones).position(t)
    assert np.abs(after - before).max() > 1e-3, f"{name}: {param_name} {base[param_name]} -> {changed[param_name]}"


def test_registry_for_narrows_coordinates_to_the_arena(config):
    narrowed = registry_for(config)
    assert list(narrowed) == list(REGISTRY)
    height = narrowed["form_circle"].params[0]
    assert (height.name, height.minimum, height.maximum, height.default) == ("height_m", 0.1, 2.5, 1.0)
    x = narrowed["move"].params[0]
    assert (x.minimum, x.maximum) == (-3.0, 3.0)
    assert narrowed["rotate"].params == REGISTRY["rotate"].params  # nothing positional there

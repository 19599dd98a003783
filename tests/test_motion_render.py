"""Rendering to a Reference: timing, continuity, timed waypoints, waypoint modality; the CLI and
the gallery."""

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from swarmgpt.config import load_config
from swarmgpt.motion import REGISTRY, parse_choreography, render
from swarmgpt.motion.types import Reference
from swarmgpt.music.types import analysis_from_beats

BEAT = 0.5


@pytest.fixture(scope="module")
def config():
    return load_config(drones=10)


@pytest.fixture(scope="module")
def analysis():
    # Beats start at 0.25 s, so the show holds before the first beat; the song ends at 33 s.
    return analysis_from_beats(0.25 + np.arange(64) * BEAT, duration=33.0)


def act(primitive, start, end, drones="all", **params):
    return {"primitive": primitive, "drones": drones, "start_beat": start, "end_beat": end, "params": params}


SHOW = [act("form_circle", 2, 10, height_m=1.2), act("rotate", 10, 18, angle_deg=90),
        act("spiral", 18, 34, turns=0.5, radius_factor=1.3), act("wave", 36, 52, mu1=2),
        act("helix", 52, 60, drones=[0, 2, 4], turns=0.25, rise_m=0.3), act("move_z", 56, 60, drones=[1], dz_m=-0.3)]


@pytest.fixture(scope="module")
def choreography(analysis, config):
    return parse_choreography({"actions": SHOW}, analysis, config)


def test_reference_timing_and_shapes(choreography, analysis, config):
    ref = render(choreography, analysis, config)
    assert ref.rate_hz == config.filter.rate_hz
    np.testing.assert_allclose(ref.t, np.arange(ref.t.size) / ref.rate_hz)
    assert ref.t[0] == 0.0 and ref.t[-1] <= analysis.duration < ref.t[-1] + 1 / ref.rate_hz
    assert ref.pos.shape == ref.vel.shape == (10, ref.t.size, 3)
    before = ref.t <= analysis.beat_times[2]
    np.testing.assert_allclose(ref.pos[:, before], np.broadcast_to(config.positions[:, None], ref.pos[:, before].shape))
    fast = render(choreography, analysis, config, rate_hz=50.0)
    assert fast.rate_hz == 50.0 and fast.t.size == int(33.0 * 50) + 1


def test_timed_waypoints_are_action_boundaries_with_a_mask(choreography, analysis, config):
    ref = render(choreography, analysis, config)
    assert ref.waypoint_beats.tolist() == [2, 10, 18, 34, 36, 52, 56, 60]
    np.testing.assert_allclose(ref.waypoint_times, analysis.beat_times[ref.waypoint_beats])
    mask = ref.waypoint_mask
    assert mask[:, :6].all()
    assert mask[:, 6].tolist() == [d == 1 for d in range(10)]  # only move_z starts at beat 56
    assert mask[:, 7].tolist() == [d in (0, 1, 2, 4) for d in range(10)]
    fine = render(choreography, analysis, config, rate_hz=200.0)
    for w, time in enumerate(ref.waypoint_times):
        k = int(round(time * 200.0))
        assert abs(fine.t[k] - time) < 1e-9
        np.testing.assert_allclose(ref.waypoint_pos[:, w], fine.pos[:, k], atol=1e-12)


def test_positions_and_velocities_are_continuous(choreography, analysis, config):
    ref = render(choreography, analysis, config, rate_hz=400.0)
    dt = 1 / ref.rate_hz
    step = np.linalg.norm(np.diff(ref.pos, axis=1), axis=-1)
    assert step.max() <= config.limits.v_max * dt * 1.001  # no jumps anywhere, also at boundaries
    jump = np.linalg.norm(np.diff(ref.vel, axis=1), axis=-1)
    assert jump.max() <= config.limits.a_max * dt * 1.001  # velocity continuous too
    # The velocity is the derivative of the position.
    central = (ref.pos[:, 2:] - ref.pos[:, :-2]) / (2 * dt)
    np.testing.assert_allclose(ref.vel[:, 1:-1], central, atol=2e-3)


def test_reference_round_trips_through_arrays(choreography, analysis, config, tmp_path):
    ref = render(choreography, analysis, config)
    np.savez(tmp_path / "ref.npz", **ref.arrays())
    back = Reference.from_arrays(np.load(tmp_path / "ref.npz"))
    for name, value in ref.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), value)


def test_waypoint_modality_passes_every_waypoint_smoothly(analysis, config):
    lifted = config.positions + [0.0, 0.0, 0.5]
    shifted = config.positions + [0.4, 0.2, 0.3]
    data = {"waypoints": [{"beat": 4, "positions": lifted.tolist()}, {"beat": 8, "positions": shifted.tolist()},
                          {"beat": 16, "positions": config.positions.tolist()}]}
    choreography = parse_choreography(data, analysis, config)
    ref = render(choreography, analysis, config, rate_hz=100.0)
    assert ref.waypoint_beats.tolist() == [4, 8, 16] and ref.waypoint_mask.all()
    np.testing.assert_allclose(ref.waypoint_pos[:, 0], lifted, atol=1e-12)
    np.testing.assert_allclose(ref.waypoint_pos[:, 1], shifted, atol=1e-12)
    np.testing.assert_allclose(ref.waypoint_pos[:, 2], config.positions, atol=1e-12)
    np.testing.assert_allclose(ref.vel[:, 0], 0.0, atol=1e-12)  # starts at rest
    np.testing.assert_allclose(ref.pos[:, 0], config.positions)
    after = ref.t >= analysis.beat_times[16]
    np.testing.assert_allclose(ref.pos[:, after], np.broadcast_to(config.positions[:, None], ref.pos[:, after].shape), atol=1e-12)
    # Monotone interpolation never overshoots the waypoints' box.
    low = np.minimum.reduce([config.positions, lifted, shifted])
    high = np.maximum.reduce([config.positions, lifted, shifted])
    assert np.all(ref.pos >= low[:, None] - 1e-12) and np.all(ref.pos <= high[:, None] + 1e-12)
    dt = 1 / ref.rate_hz
    assert np.linalg.norm(np.diff(ref.pos, axis=1), axis=-1).max() <= config.limits.v_max * dt


def cli_app():
    from swarmgpt.cli import motion_cmd

    app = typer.Typer()
    motion_cmd.register(app)
    app.command("version")(lambda: None)  # a second command keeps "primitives" a subcommand
    return app


def test_primitives_command_lists_the_registry():
    result = CliRunner().invoke(cli_app(), ["primitives"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    for name in REGISTRY:
        assert name in result.output
    assert "angle_deg -720..720 deg (required)" in result.output
    assert "points [[x, y, z], ...] m (required)" in result.output


def test_primitives_gallery_writes_small_gifs(tmp_path):
    import imageio.v3 as iio

    result = CliRunner().invoke(cli_app(), ["primitives", "--gallery", str(tmp_path), "--only", "wave", "--only", "swap"])
    assert result.exit_code == 0, result.output
    for name in ("wave", "swap"):
        path = tmp_path / f"{name}.gif"
        assert 0 < path.stat().st_size < 300_000
        frames = iio.imread(path, index=None)
        assert frames.shape[0] > 20 and not np.all(frames[0] == frames[len(frames) // 2])
    result = CliRunner().invoke(cli_app(), ["primitives", "--gallery", str(tmp_path), "--only", "dance"])
    assert result.exit_code != 0


def test_validate_command_prints_every_problem_or_the_limits(tmp_path, config, analysis):
    path = tmp_path / "show.json"
    path.write_text(json.dumps({"actions": [act("rotate", 0, 2, angle_deg=300), act("helix", 4, 8, turns=9, rise_m=0.2)]}))
    runner = CliRunner()
    bad = runner.invoke(cli_app(), ["validate", str(path), "--bpm", "120", "--duration", "20"])
    assert bad.exit_code == 2
    assert "action 1 (helix): param turns=9 is above its maximum 4" in bad.output
    assert "action 0 (rotate) drone" in bad.output and "limit 1.73 m/s" in bad.output
    saved = tmp_path / "song.analysis.json"
    saved.write_text(analysis.to_json())
    path.write_text(json.dumps({"actions": SHOW}))
    good = runner.invoke(cli_app(), ["validate", str(path), "--analysis", str(saved)], env={"COLUMNS": "200"})
    assert good.exit_code == 0, good.output
    assert "valid (primitives)" in good.output and "/ 1.73 m/s" in good.output
    assert good.output.count("m/s²") == len(SHOW)


def test_render_refuses_an_unvalidated_choreography_it_cannot_plan(analysis, config):
    from swarmgpt.errors import ChoreographyError
    from swarmgpt.motion.types import Action, Choreography

    too_big = Choreography("primitives", (Action("form_circle", "all", 0, 8, {"height_m": 1.0, "radius_m": 5.0}),))
    with pytest.raises(ChoreographyError, match="action 0: the formation is 10.00 m across in x"):
        render(too_big, analysis, config)


# -- the even pace ---------------------------------------------------------------------------
def test_even_pace_keeps_the_path_and_flies_it_steadily(config):
    from swarmgpt.motion.path import path_limits, straight_path
    from swarmgpt.motion.timeline import RAMP_SHARE, evenly_paced

    start, end = config.positions, config.positions + [2.0, 0.0, 0.5]
    eased = straight_path(start, end, 8.0)
    even = evenly_paced(eased)
    t = np.linspace(0.0, 8.0, 801)
    pos, vel, acc = even.derivatives(t)
    np.testing.assert_array_equal(pos[:, 0], start)
    np.testing.assert_allclose(pos[:, -1], end, atol=1e-12)
    # the same points in the same order: every sample lies on the segment, progress rising
    progress = (pos - start[:, None]) @ np.array([2.0, 0.0, 0.5]) / 4.25
    np.testing.assert_allclose(pos, start[:, None] + progress[..., None] * np.array([2.0, 0.0, 0.5]), atol=1e-12)
    assert np.all(np.diff(progress, axis=1) >= -1e-12)
    speed = np.linalg.norm(vel, axis=-1)
    mean = np.sqrt(4.25) / 8.0
    assert speed[:, 0].max() < 1e-6 and speed[:, -1].max() < 1e-6  # at rest on the beats
    middle = (t >= RAMP_SHARE * 8.0) & (t <= (1 - RAMP_SHARE) * 8.0)
    np.testing.assert_allclose(speed[:, middle], mean / (1 - RAMP_SHARE), rtol=1e-6)  # steady, not a bell
    assert path_limits(eased).peak_speed.max() == pytest.approx(1.875 * mean, rel=1e-6)
    assert np.abs(np.diff(acc, axis=1)).max() < 0.01  # the acceleration is continuous


def test_the_flown_path_is_even_unless_a_rate_or_a_limit_says_otherwise(config):
    from swarmgpt.motion.path import path_limits
    from swarmgpt.motion.timeline import flown_path

    def peak_over_mean(primitive, duration, **params):
        path = flown_path(REGISTRY[primitive], config.positions, duration, params, config)
        t = np.linspace(0.0, duration, 2001)
        speed = np.linalg.norm(path.derivatives(t)[1], axis=-1)
        moving = speed.max(axis=1) > 1e-6
        return float(np.median(speed.max(axis=1)[moving] / speed.mean(axis=1)[moving]))

    assert peak_over_mean("rotate", 8.0, angle_deg=90) == pytest.approx(1.25, rel=1e-3)
    # a wave states its speed in m/s: retimed it would not fly it, so it keeps its own time
    wave = flown_path(REGISTRY["wave"], config.positions, 8.0, {"mu1": 2}, config)
    plain = REGISTRY["wave"].plan(config.positions, 8.0, {"mu1": 2}, config)
    t = np.linspace(0.0, 8.0, 81)
    np.testing.assert_array_equal(wave.position(t), plain.position(t))
    # a short climb: the even pace's ramps would accelerate beyond a_max, the eased path does not
    a_max = config.limits.a_max
    duration = float(np.sqrt(1.5 * 0.9 / (0.2 * 0.8) / (1.1 * a_max)))  # even pace: 1.1 a_max
    assert peak_over_mean("move_z", duration, dz_m=0.9) == pytest.approx(1.875, rel=1e-3)
    flown = flown_path(REGISTRY["move_z"], config.positions, duration, {"dz_m": 0.9}, config)
    assert path_limits(flown).peak_acceleration.max() <= a_max

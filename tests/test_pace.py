"""The pace within an action follows its beats' loudness: the same path in the same order, its
progress faster on louder beats, start and end on their beats, within the limits."""

import dataclasses

import numpy as np
import pytest

from swarmgpt.config import load_config
from swarmgpt.motion import REGISTRY, parse_choreography, render
from swarmgpt.motion.path import path_limits
from swarmgpt.motion.timeline import PACE_SPREAD, flown_path, loudness_progress, smoothed_pace
from swarmgpt.motion.validate import implied_limits
from swarmgpt.music.energy import beat_pace
from swarmgpt.music.types import analysis_from_beats

BEAT = 0.5


@pytest.fixture(scope="module")
def config():
    return load_config(drones=10)


def song(dbfs: np.ndarray):
    times = 0.25 + np.arange(dbfs.size) * BEAT
    return dataclasses.replace(analysis_from_beats(times, duration=float(times[-1] + 1.0)), beat_dbfs=dbfs)


#: One rotation over beats 0-16 of a song that swells 12 dB over them (and a flat twin).
CRESCENDO = np.concatenate([np.linspace(-32.0, -20.0, 17), np.full(7, -20.0)])
TURN = {"actions": [{"primitive": "rotate", "drones": "all", "start_beat": 0, "end_beat": 16,
                     "params": {"angle_deg": 180, "axis": "z"}}]}


def _speeds(analysis, config):
    reference = render(parse_choreography(TURN, analysis, config), analysis, config)
    inside = (reference.t >= analysis.beat_times[0]) & (reference.t <= analysis.beat_times[16])
    return reference, reference.t[inside], np.linalg.norm(reference.vel[:, inside], axis=-1).mean(axis=0)


def test_the_speed_rises_with_a_crescendo_inside_one_action(config):
    loud, t, speed = _speeds(song(CRESCENDO), config)
    flat, _, even = _speeds(song(np.full(CRESCENDO.size, -20.0)), config)
    quarters = np.array_split(np.arange(t.size), 4)
    middle = [speed[q].mean() for q in quarters[1:3]]
    assert middle[1] >= 1.3 * middle[0]  # measured 1.57x: it rises with the music
    even_middle = [even[q].mean() for q in quarters[1:3]]
    assert even_middle[1] == pytest.approx(even_middle[0], rel=1e-3)  # flat music: the even pace
    # the same path: same mean speed, same start and end on the beats, at rest there
    assert speed.mean() == pytest.approx(even.mean(), rel=2e-3)
    for beat in (0, 16):
        k = int(np.argmin(np.abs(loud.t - song(CRESCENDO).beat_times[beat])))
        np.testing.assert_allclose(loud.pos[:, k], flat.pos[:, k], atol=1e-9)
        assert np.abs(loud.vel[:, k]).max() < 1e-3
    # the validator sees the same flown path as the renderer, within the limits
    limits = implied_limits(parse_choreography(TURN, song(CRESCENDO), config), song(CRESCENDO), config)
    assert limits[0].peak_speed.max() == pytest.approx(np.linalg.norm(loud.vel, axis=-1).max(), rel=0.02)
    assert limits[0].peak_speed.max() <= config.limits.v_max


def test_the_time_law_starts_and_ends_on_its_beats_at_rest():
    u = np.linspace(0.0, 1.0, 17)
    law = loudness_progress(u, beat_pace(CRESCENDO[:17]))
    x = np.linspace(0.0, 1.0, 4001)
    h = 1e-5
    p = law(x)
    rate = (law(x + h) - law(x - h)) / (2 * h)
    curvature = (law(x + h) - 2 * p + law(x - h)) / h ** 2
    assert p[0] == 0.0 and p[-1] == 1.0 and np.all(np.diff(p) > -1e-12)
    assert abs(rate[0]) < 1e-6 and abs(rate[-1]) < 1e-6 and abs(curvature[0]) < 1e-4
    # P'' continuous (the acceleration too): steps of 1/4000 change it by at most what its
    # steepest ramp does (the even pace's: 0.05), far from a jump (P'' reaches ~10)
    assert np.abs(np.diff(curvature)).max() < 0.2
    assert rate[3000] / rate[1000] == pytest.approx(smoothed_pace(beat_pace(CRESCENDO[:17]))[12]
                                                    / smoothed_pace(beat_pace(CRESCENDO[:17]))[4], rel=0.05)
    assert loudness_progress(u, np.full(17, 3.0)) is None  # a flat pace is the even pace
    spread = smoothed_pace(beat_pace(np.array([-60.0, -60.0, -20.0, -20.0, -20.0])))
    assert spread.min() >= 1 / PACE_SPREAD - 1e-12 and spread.max() <= PACE_SPREAD + 1e-12


def test_an_action_shorter_than_the_smoothing_window_gets_a_pace_per_beat():
    """A 4-beat action (one bar) whose loudness varies: the pace has one value per beat, each
    the window's average cut at the run's ends (a 200-drone design of a fresh song crashed in
    the interpolation when the pace came back the window's length, 5)."""
    pace = beat_pace(np.array([-30.0, -12.0, -30.0, -12.0]))
    smoothed = smoothed_pace(pace)
    assert smoothed.shape == (4,)
    window = np.array([0.5, 1.0, 1.0, 1.0, 0.5])
    by_hand = [sum(window[k - i + 2] * pace[k] for k in range(4) if abs(k - i) <= 2)
               / sum(window[k - i + 2] for k in range(4) if abs(k - i) <= 2) for i in range(4)]
    expected = np.clip(np.array(by_hand) / np.mean(by_hand), 1 / PACE_SPREAD, PACE_SPREAD)
    np.testing.assert_allclose(smoothed, expected, rtol=1e-12)
    law = loudness_progress(np.linspace(0.0, 1.0, 4), pace)
    assert law is not None and law(np.array([0.0]))[0] == 0.0 and law(np.array([1.0]))[0] == pytest.approx(1.0)


def test_a_pace_that_would_break_a_limit_falls_back_to_the_even_pace(config):
    # a short fast turn: the even pace keeps the limits, the loudness pace would not
    start = np.asarray(config.positions, dtype=float)
    law = loudness_progress(np.linspace(0.0, 1.0, 9), beat_pace(np.linspace(-44.0, -20.0, 9)))
    for angle in (90, 200):
        even = flown_path(REGISTRY["rotate"], start, 4.0, {"angle_deg": angle}, config)
        paced = flown_path(REGISTRY["rotate"], start, 4.0, {"angle_deg": angle}, config, progress=law)
        t = np.linspace(0.0, 4.0, 401)
        same = np.allclose(paced.position(t), even.position(t))
        peak = path_limits(paced).peak_speed.max()
        assert peak <= config.limits.v_max
        # 90 degrees: room to follow the music; 200 degrees: the music's pace would pass v_max
        assert same == (angle == 200), (angle, peak)

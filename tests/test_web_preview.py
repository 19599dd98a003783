"""The viewer's preview of a saved show (swarmgpt.preview/2, through its binary container),
checked against independent brute-force numbers.

``handmade_show`` writes a complete show folder whose trajectories are built here by hand (a
slow turn, one known 10 cm push, optionally one known collision) and whose certificate states
what was built; the web tests use it wherever they need a show but not the pipeline.
"""

from __future__ import annotations

import gzip
import tempfile
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from swarmgpt import pipeline
from swarmgpt.config import load_config
from swarmgpt.motion.types import Action, Choreography, Reference
from swarmgpt.music.types import analysis_from_beats
from swarmgpt.safety.types import SafetyReport, Trajectories, Violation
from swarmgpt.show import ShowVersion, add_version, load_show, now_iso, save_new_show
from swarmgpt.web import preview
from swarmgpt.web.preview import closest_pair_distance, resample, window_reduce

RATE = 100.0  # Hz of the hand-built trajectories
PUSH = (2.0, 3.0)  # s: drone 0 flies 10 cm above its design in this interval
COLLISION = (4.0, 4.5)  # s: drone 1 sits on drone 0 in this interval (when asked for)


def click_song(path: Path, duration: float = 6.0, bpm: float = 120.0, rate: int = 22050) -> Path:
    """A WAV of short 1 kHz clicks on every beat (first beat at 0.5 s)."""
    t = np.arange(int(duration * rate)) / rate
    signal = np.zeros_like(t)
    for beat in np.arange(0.5, duration, 60.0 / bpm):
        near = (t >= beat) & (t < beat + 0.03)
        signal[near] = 0.5 * np.sin(2 * np.pi * 1000 * (t[near] - beat))
    sf.write(path, signal, rate)
    return path


def handmade_version(number: int, n_drones: int, duration: float, collide: bool,
                     turn_deg: float = 90.0, t_start: float = 0.0,
                     song_duration: float | None = None) -> tuple[ShowVersion, object]:
    """``t_start`` < 0: the flight begins before the song (as a take-off does); a
    ``song_duration`` shorter than ``duration``: it ends after the song (as a landing does)."""
    song_duration = duration if song_duration is None else song_duration
    config = load_config(None, drones=n_drones)
    t = t_start + np.arange(int(round((duration - t_start) * RATE)) + 1) / RATE
    start = config.positions
    centre = start.mean(axis=0)
    angle = np.radians(turn_deg) * (t - t_start) / (duration - t_start)
    cos, sin = np.cos(angle)[None, :], np.sin(angle)[None, :]
    dx, dy = (start[:, 0] - centre[0])[:, None], (start[:, 1] - centre[1])[:, None]
    designed = np.stack([centre[0] + cos * dx - sin * dy, centre[1] + sin * dx + cos * dy,
                         np.repeat(start[:, 2:3], t.size, axis=1)], axis=-1)
    flown = designed.copy()
    push = (t >= PUSH[0]) & (t < PUSH[1])
    flown[0, push, 2] += 0.1
    if collide:
        overlap = (t >= COLLISION[0]) & (t < COLLISION[1])
        flown[1, overlap] = flown[0, overlap]
    vel = np.gradient(designed, t, axis=1)
    beats = np.arange(0.5, song_duration, 0.5)
    waypoint_beats = np.arange(0, beats.size, 4)
    reference = Reference(rate_hz=RATE, t=t, pos=designed, vel=vel,
                          waypoint_times=beats[waypoint_beats],
                          waypoint_pos=resample(t, designed, beats[waypoint_beats]),
                          waypoint_mask=np.ones((n_drones, waypoint_beats.size), bool),
                          waypoint_beats=waypoint_beats)
    control_rate = 8.0
    steps = int((duration - t_start) * control_rate) + 1
    fallback = np.zeros((steps, n_drones), int)
    fallback[int((PUSH[0] - t_start) * control_rate), 0] = 1
    trajectories = Trajectories(
        rate_hz=RATE, t=t, pos=flown, vel=np.gradient(flown, t, axis=1),
        acc=np.gradient(np.gradient(flown, t, axis=1), t, axis=1), control_rate_hz=control_rate,
        ref_pos=resample(t, flown, t_start + np.arange(steps) / control_rate),
        ref_vel=np.zeros((n_drones, steps, 3)), iterations=np.full((steps, n_drones), 20),
        converged=np.ones((steps, n_drones), bool), residual=np.zeros((steps, n_drones)),
        fallback=fallback)
    violations = (Violation("collision", (0, 1), COLLISION[0], COLLISION[1], 0.0, 1.0,
                            "drones 0 and 1 overlap from 4.00 s to 4.50 s (scaled distance 0.00)"),
                  ) if collide else ()
    if n_drones <= 40:
        scaled, euclid = brute_force_minima(flown, config.theta)
    else:  # a big swarm: the sweep, tested equal to the pair loop below
        scaled, euclid = closest_pair_distance(flown, config.theta), closest_pair_distance(flown, np.ones(3))
    # certificate.json holds finite numbers only; a lone drone gets a large stand-in distance
    scaled, euclid = np.minimum(scaled, 1e3), np.minimum(euclid, 1e3)
    report = SafetyReport(safe=not collide, sample_rate_hz=RATE,
                          min_scaled_distance=float(scaled.min()), min_distance_m=float(euclid.min()),
                          max_speed_mps=float(np.linalg.norm(trajectories.vel, axis=-1).max()),
                          max_acceleration_mps2=0.0, min_thrust_mps2=9.81, max_thrust_mps2=9.81,
                          arena_overshoot_m=0.0, max_waypoint_error_m=0.0,
                          mean_deviation_m=float(np.linalg.norm(flown - designed, axis=-1).mean()),
                          violations=violations)
    choreography = Choreography("primitives", (Action("rotate", "all", 0, int(beats.size) - 1,
                                                      {"angle_deg": turn_deg, "axis": "z"}),))
    version = ShowVersion(number=number, choreography=choreography, reference=reference,
                          trajectories=trajectories, report=report,
                          note=f"hand-made test version {number}", created=now_iso())
    return version, config


def handmade_show(folder: Path, n_drones: int = 3, duration: float = 6.0, collide: bool = False,
                  versions: int = 1, t_start: float = 0.0, song_duration: float | None = None):
    """Save a show folder with ``versions`` hand-made versions (each turns a little further)."""
    song_duration = duration if song_duration is None else song_duration
    first, config = handmade_version(1, n_drones, duration, collide, t_start=t_start,
                                     song_duration=song_duration)
    beats = np.arange(0.5, song_duration, 0.5)
    chords = ["C:maj" if (i // 4) % 2 == 0 else "A:min" for i in range(beats.size)]
    with tempfile.TemporaryDirectory() as scratch:  # the show keeps its own copy of the song
        song = click_song(Path(scratch) / "song.wav", song_duration)
        show = save_new_show(folder, song, analysis_from_beats(beats, chords, song_duration), config,
                             first)
    for number in range(2, versions + 1):
        show = add_version(show, handmade_version(number, n_drones, duration, collide,
                                                  turn_deg=90.0 * number, t_start=t_start,
                                                  song_duration=song_duration)[0])
    return show


def brute_force_minima(pos: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pair minima by an explicit loop over pairs (the reference for ``pair_minima``)."""
    scaled = np.full(pos.shape[1], np.inf)
    euclid = np.full(pos.shape[1], np.inf)
    for i, j in combinations(range(pos.shape[0]), 2):
        diff = pos[i] - pos[j]
        scaled = np.minimum(scaled, np.sqrt(((diff / theta) ** 2).sum(axis=1)))
        euclid = np.minimum(euclid, np.sqrt((diff ** 2).sum(axis=1)))
    return scaled, euclid


@pytest.fixture
def unsafe_show(tmp_path):
    return handmade_show(tmp_path / "unsafe", n_drones=4, collide=True)


def preview_of(show):
    """The preview as the browser gets it: encoded, compressed, then decoded."""
    wire = preview.compress(preview.encode(preview.preview_arrays(show)))
    return preview.decode(gzip.decompress(wire))


def frame_times(payload):
    return payload["t0"] + np.arange(payload["n_frames"]) / payload["rate_hz"]


def test_positions_are_the_flown_trajectories_at_the_preview_rate_within_a_millimetre(unsafe_show):
    payload = preview_of(unsafe_show)
    flown = unsafe_show.current.trajectories
    assert payload["format"] == "swarmgpt.preview/2"
    assert payload["rate_hz"] == 25.0 and payload["n_drones"] == 4 and payload["t0"] == 0.0
    assert payload["n_frames"] == int(6.0 * 25) + 1
    step = int(RATE / 25)  # every 4th 100 Hz sample is a preview frame
    error = np.abs(payload["positions"] - flown.pos[:, ::step].transpose(1, 0, 2))
    assert error.max() <= preview.POSITION_STEP_M / 2 + 1e-9


def test_min_distance_curve_matches_brute_force_and_shows_the_collision(unsafe_show):
    payload = preview_of(unsafe_show)
    flown = unsafe_show.current.trajectories
    scaled, _ = brute_force_minima(flown.pos, unsafe_show.config.theta)
    frame_of_sample = np.floor(flown.t * 25 + 0.5).astype(int)
    curve = payload["min_scaled_distance"]
    for k in (0, 50, 100, 110, 149):
        window = frame_of_sample == k
        assert curve[k] == pytest.approx(scaled[window].min(), abs=1e-4)
    times = frame_times(payload)
    inside = (times > COLLISION[0] + 0.05) & (times < COLLISION[1] - 0.05)
    assert curve[inside].max() < 1e-6
    assert curve[times < COLLISION[0] - 0.1].min() >= 1.0


def test_a_big_show_measures_its_curves_on_the_frames(unsafe_show, monkeypatch):
    monkeypatch.setattr(preview, "DENSE_SAMPLE_BUDGET", 0)
    payload = preview_of(unsafe_show)
    at_frames = resample(unsafe_show.current.trajectories.t, unsafe_show.current.trajectories.pos,
                         frame_times(payload))
    scaled, _ = brute_force_minima(at_frames, unsafe_show.config.theta)
    np.testing.assert_allclose(payload["min_scaled_distance"], scaled, atol=1e-5)


def test_deviation_shows_where_the_flight_left_the_design(unsafe_show):
    payload = preview_of(unsafe_show)
    deviation = payload["deviation_max_m"]
    times = frame_times(payload)
    pushed = (times > PUSH[0] + 0.05) & (times < PUSH[1] - 0.05)
    assert deviation[pushed] == pytest.approx(0.1, abs=1e-6)
    calm = (times < PUSH[0] - 0.05) | ((times > PUSH[1] + 0.05) & (times < COLLISION[0] - 0.05))
    assert deviation[calm].max() < 1e-6
    # the mean over 4 drones of one 10 cm push
    assert payload["deviation_mean_m"][pushed] == pytest.approx(0.025, abs=1e-6)


def test_certificate_offenders_fallbacks_and_music_annotations(unsafe_show):
    payload = preview_of(unsafe_show)
    assert payload["certificate"]["safe"] is False
    assert payload["offending_pairs"] == [{
        "drones": [0, 1], "t_start": 4.0, "t_end": 4.5, "value": 0.0,
        "message": unsafe_show.current.report.violations[0].message}]
    assert payload["fallbacks"] == [{"time": 2.0, "drones": [0]}]
    beats = payload["beats"]
    assert len(beats) == unsafe_show.analysis.n_beats
    assert [b["bar"] for b in beats[:5]] == [True, False, False, False, True]
    assert payload["chords"][0] == {"start": 0.5, "end": 2.5, "label": "C:maj"}
    assert payload["chords"][1]["label"] == "A:min" and payload["chords"][1]["start"] == 2.5
    assert payload["chords"][-1]["end"] == payload["song_duration"]
    lights = pipeline.show_lights(unsafe_show, rate_hz=25.0).at(frame_times(payload))
    expected = np.round(np.clip(lights, 0, 1) * 255).astype(np.uint8).transpose(1, 0, 2)
    np.testing.assert_array_equal(payload["colors"], expected)
    assert payload["arena"]["min"] == list(unsafe_show.config.arena.min)


def test_a_flight_that_takes_off_before_the_song_starts_its_frames_there(tmp_path):
    show = handmade_show(tmp_path / "takeoff", n_drones=3, t_start=-2.0)
    payload = preview_of(show)
    flown = show.current.trajectories
    assert payload["t0"] == -2.0 and payload["song_duration"] == 6.0
    assert payload["n_frames"] == 8 * 25 + 1
    at = frame_times(payload)
    expected = resample(flown.t, flown.pos, at).transpose(1, 0, 2)
    assert np.abs(payload["positions"] - expected).max() <= preview.POSITION_STEP_M / 2 + 1e-9
    assert payload["fallbacks"] == [{"time": 2.0, "drones": [0]}]


def test_one_drone_has_no_pairs(tmp_path):
    payload = preview_of(handmade_show(tmp_path / "solo", n_drones=1))
    assert np.isnan(payload["min_scaled_distance"]).all()


def test_an_earlier_version_previews_its_own_trajectories(tmp_path):
    show = handmade_show(tmp_path / "two", versions=2)
    a, b = preview_of(load_show(show.folder, 1)), preview_of(load_show(show.folder, 2))
    assert (a["version"], b["version"]) == (1, 2)
    assert not np.allclose(a["positions"], b["positions"])


@pytest.mark.parametrize("n_drones, grid", [(2, False), (30, False), (64, True)])
def test_closest_pair_distance_equals_the_pair_loop(n_drones, grid):
    rng = np.random.default_rng(n_drones)
    pos = rng.normal(size=(n_drones, 400, 3))
    if grid:  # a formation on a grid, where many pairs tie
        side = np.arange(8) * 0.5
        pos = np.stack(np.meshgrid(side, side, [1.0]), axis=-1).reshape(-1, 1, 3) + 0.0 * pos
    theta = np.array([0.25, 0.25, 0.6])
    np.testing.assert_allclose(closest_pair_distance(pos, theta),
                               brute_force_minima(pos, theta)[0], rtol=1e-12)


def test_resample_and_window_reduce():
    t = np.linspace(0.0, 2.0, 21)
    values = np.stack([np.stack([t, t ** 2, -t], axis=-1)])
    wanted = np.array([-1.0, 0.05, 1.234, 3.0])
    out = resample(t, values, wanted)
    for axis in range(3):
        np.testing.assert_allclose(out[0, :, axis], np.interp(wanted, t, values[0, :, axis]))
    series = np.arange(21, dtype=float)  # 10 Hz samples; frames every 0.3 s
    # frame 1 covers [0.15, 0.45): the samples at 0.2, 0.3, 0.4 s
    assert window_reduce(series, t, 1 / 0.3, 7, "min")[1] == 2.0
    assert window_reduce(series, t, 1 / 0.3, 7, "max")[1] == 4.0
    assert window_reduce(series, t, 1 / 0.3, 7, "mean")[1] == pytest.approx(3.0)
    # frames that start before the samples: frame 1 of t0 = -0.3 covers [-0.15, 0.15)
    assert window_reduce(series, t, 1 / 0.3, 8, "max", t0=-0.3)[1] == 1.0
    # more frames than samples: empty frames take the nearest later sample
    sparse = window_reduce(np.array([5.0, 7.0]), np.array([0.0, 1.0]), 4.0, 5, "max")
    np.testing.assert_array_equal(sparse, [5.0, 7.0, 7.0, 7.0, 7.0])


def test_the_container_refuses_other_bytes():
    with pytest.raises(ValueError, match="not a swarmgpt preview"):
        preview.decode(b"{}")


def test_a_flight_that_lands_after_the_song_keeps_its_frames_to_touchdown(tmp_path):
    show = handmade_show(tmp_path / "landing", n_drones=2, duration=7.5, song_duration=6.0)
    payload = preview_of(show)
    assert payload["song_duration"] == 6.0
    assert 7.5 <= payload["t_end"] < 7.5 + 1 / 25  # the first frame at or after touchdown
    assert payload["n_frames"] == 189
    flown = show.current.trajectories
    np.testing.assert_allclose(payload["positions"][-1], flown.pos[:, -1], atol=preview.POSITION_STEP_M)

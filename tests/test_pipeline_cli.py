"""The whole product through the real `swarmgpt` command: create → check → simulate → every
export, each export parsed back and compared with the certified trajectories."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import songs
from swarmgpt.export import crazyswarm, skyc
from swarmgpt.show import load_show

SWARMGPT = [sys.executable, "-m", "swarmgpt.cli"]
CHOREOGRAPHY = {"modality": "primitives", "actions": [
    {"primitive": "form_circle", "drones": "all", "start_beat": 2, "end_beat": 8, "params": {}},
    {"primitive": "rotate", "drones": "all", "start_beat": 8, "end_beat": 16,
     "params": {"angle_deg": 120, "axis": "z"}},
    {"primitive": "move_z", "drones": [0, 2], "start_beat": 16, "end_beat": 22, "params": {"dz_m": 0.4}},
]}


def short_song() -> Path:
    """A 26-beat band song at 120 BPM (about 14 s), rendered through fluidsynth."""
    arr = songs.Arrangement("pipeline_120", n_beats=26, tempo=120)
    labels = songs.lay_chords(arr, ["C:maj", "A:min", "F:maj", "G:maj"], 0, 6)
    songs.rock_drums(arr, 0, 6)
    songs.bass_line(arr, "bass", labels, 0, pattern=(0, 1, 2, 3), dur=0.8, low=36)
    songs.block_chords(arr, "piano", labels, 0, low=60, vel=70)
    return songs.render(arr)


def run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run([*SWARMGPT, *args], capture_output=True, text=True, timeout=600,
                            env={**os.environ, "COLUMNS": "120"})
    if check and result.returncode != 0:
        raise AssertionError(f"swarmgpt {' '.join(args)} exited {result.returncode}:\n{result.stderr[-3000:]}")
    return result


@pytest.fixture(scope="module")
def made_show(tmp_path_factory):
    if not songs.have_renderer():
        pytest.fail("fluidsynth and the GM soundfont are needed (scripts/setup.sh --dev installs them)")
    folder = tmp_path_factory.mktemp("e2e") / "show"
    choreography = folder.parent / "choreography.json"
    choreography.write_text(json.dumps(CHOREOGRAPHY))
    run("create", str(short_song()), "--drones", "4", "--choreography", str(choreography), "--out", str(folder))
    return folder


def test_create_saves_a_certified_show(made_show):
    report = json.loads(run("check", str(made_show), "--json").stdout)
    assert report["safe"] is True and report["violations"] == [] and report["filter_hints"] == []
    assert report["min_scaled_distance"] >= 1.0
    assert report["max_speed_mps"] <= 1.73 + 1e-6
    show = load_show(made_show)
    assert show.current.trajectories.n_drones == 4
    assert show.current.report.to_dict() == {k: v for k, v in report.items() if k in show.current.report.to_dict()}


def test_simulation_tracks_the_show_without_contact(made_show):
    run("simulate", str(made_show))
    show = load_show(made_show)
    folder = next((made_show / "versions").iterdir())
    summary = json.loads((folder / "simulation.json").read_text())
    assert summary["contacts"] == 0
    assert summary["error_overall_mean_m"] < 0.06  # cm-level tracking after the z compensation
    with np.load(folder / "simulation.npz") as sim:
        assert sim["pos"].shape[0] == show.config.n_drones


def test_every_export_reads_back_as_the_certified_show(made_show):
    result = run("export", str(made_show), "--format", "all")
    out = made_show / "exports"
    show = load_show(made_show)
    traj = show.current.trajectories

    # Crazyswarm2 CSVs: the exact column layout, positions within a few mm, certified again.
    first = sorted((out / "crazyswarm").glob("cf*_part*.csv"))[0]
    header = first.read_text().splitlines()[0]
    assert header == "duration," + ",".join(f"{a}^{k}" for a in ("x", "y", "z", "yaw") for k in range(8)) + ","
    # Read as Crazyswarm2's uav_trajectory does: 33 numbers per row after the header.
    rows = np.loadtxt(first, delimiter=",", skiprows=1, usecols=range(33), ndmin=2)
    assert 1 <= rows.shape[0] <= 31 and np.all(rows[:, 0] > 0)
    t, pos, _, _ = crazyswarm.evaluate_folder(out / "crazyswarm", rate_hz=100.0)
    reference = np.stack([[np.interp(t, traj.t, traj.pos[n, :, k]) for k in range(3)]
                          for n in range(traj.n_drones)]).transpose(0, 2, 1)
    assert np.abs(pos - reference).max() < 0.006
    poly_certificate = json.loads((out / "crazyswarm" / "certificate.json").read_text())
    assert poly_certificate["safe"] is True
    assert "Crazyflie fit" in result.stderr

    # Skybrush: show.json structure, the song inside, Bézier positions within a few mm.
    parsed = skyc.read(out / "show.skyc")
    assert parsed.show["version"] == 1 and len(parsed.drones) == 4
    assert parsed.show["media"]["audio"]["mediaType"] == "audio/mpeg" and parsed.audio[:3] == b"ID3"
    times = np.linspace(traj.t[0], traj.t[-1], 200)
    expected = np.stack([[np.interp(times, traj.t, traj.pos[n, :, k]) for k in range(3)]
                         for n in range(4)]).transpose(0, 2, 1)
    # Skybrush's clock starts with the take-off: show time t is t - t[0] there.
    assert np.abs(parsed.positions(times - traj.t[0]) - expected).max() < 0.006

    # Setpoints at the control rate: the references the filter sends.
    table = np.loadtxt(out / "setpoints.csv", delimiter=",", skiprows=1)
    assert table.shape[1] == 12
    drone1 = table[table[:, 1] == 1]
    np.testing.assert_allclose(drone1[:, 2:5], traj.ref_pos[1], atol=1e-4)

    # Video: an h264 stream and an aac stream of the show's length, and a poster frame.
    ffmpeg = __import__("imageio_ffmpeg").get_ffmpeg_exe()
    probe = subprocess.run([ffmpeg, "-hide_banner", "-i", str(out / "show.mp4")],
                           capture_output=True, text=True)
    assert "Video: h264" in probe.stderr and "Audio: aac" in probe.stderr
    assert (out / "poster.png").stat().st_size > 10_000
    assert (out / "lights.csv").read_text().startswith("t,drone,r,g,b")


def test_bad_input_is_one_line_and_exit_2(made_show, tmp_path):
    text = tmp_path / "notes.mp3"
    text.write_text("this is not audio")
    result = run("create", str(text), "--drones", "3", "--choreography", "x.json", "--out",
                 str(tmp_path / "s"), check=False)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "notes.mp3" in result.stderr
    result = run("check", str(tmp_path / "missing"), check=False)
    assert result.returncode == 2 and "no such show folder" in result.stderr
    assert not (tmp_path / "s").exists()


def test_light_settings_from_the_choreography_and_the_command_line(made_show, tmp_path):
    """The person changes the lights: in the choreography file, or per export."""
    mono = dict(CHOREOGRAPHY, lights={"palette": "mono", "mono_hue": 120, "flash_strength": 0.0,
                                       "hue_spread": 0, "section_hue_shift": 0, "saturation": 1.0})
    choreography = tmp_path / "mono.json"
    choreography.write_text(json.dumps(mono))
    folder = tmp_path / "green"
    run("create", str(load_show(made_show).song), "--drones", "4", "--choreography", str(choreography),
        "--out", str(folder))
    run("export", str(folder), "--format", "lights")
    rgb = np.loadtxt(folder / "exports" / "lights.csv", delimiter=",", skiprows=1)[:, 2:5]
    assert np.all(rgb[:, 1] >= rgb[:, 0]) and np.all(rgb[:, 1] >= rgb[:, 2])  # hue 120: green
    run("export", str(folder), "--format", "lights", "--light", "mono_hue=240")
    rgb = np.loadtxt(folder / "exports" / "lights.csv", delimiter=",", skiprows=1)[:, 2:5]
    assert np.all(rgb[:, 2] >= rgb[:, 1]) and np.all(rgb[:, 2] >= rgb[:, 0])  # hue 240: blue
    bad = run("export", str(folder), "--format", "lights", "--light", "sparkle=1", check=False)
    assert bad.returncode == 2 and "unknown setting(s) ['sparkle']" in bad.stderr

"""Setpoint and light-cue exports parsed back and compared with what they came from; atomic
writes; export_all. The Crazyswarm2 and Skybrush files have their own test files
(test_export_crazyswarm.py, test_export_skyc.py)."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from ground_shows import ground_show
from swarmgpt.errors import ExportError
from swarmgpt.export import FORMATS, crazyswarm, export_all, skyc, tables
from swarmgpt.lights import light_track
from test_sim_factory import beats_analysis


@pytest.fixture(scope="module")
def show():
    return ground_show(3)


@pytest.fixture
def song(tmp_path):
    rate = 22050
    t = np.arange(int(12.0 * rate)) / rate
    path = tmp_path / "song.wav"
    sf.write(path, 0.2 * np.sin(2 * np.pi * 440 * t), rate)
    return path


def test_crazyswarm_folder_is_replaced_atomically(show, tmp_path, monkeypatch):
    trajectories, config = show
    out = tmp_path / "cs"
    crazyswarm.write(trajectories, config, out)
    before = {p.name: p.read_text() for p in out.iterdir()}
    calls = []

    def failing(pieces):
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        return "partial"

    monkeypatch.setattr(crazyswarm, "csv_text", failing)
    with pytest.raises(OSError, match="disk full"):
        crazyswarm.write(trajectories, config, out)
    assert {p.name: p.read_text() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cs"]  # no staging folder left


def test_setpoints_table(show, tmp_path):
    trajectories, _ = show
    path = tables.write_setpoints(trajectories, tmp_path / "setpoints.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "t,drone,x,y,z,vx,vy,vz,ax,ay,az,yaw"
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    steps = trajectories.ref_pos.shape[1]
    assert rows.shape == (steps * 3, 12)
    # From the take-off (t[0] = -4 s, before the song) to the touchdown.
    np.testing.assert_allclose(rows[:, 0], np.repeat(trajectories.t[0] + np.arange(steps) / 8.0, 3), atol=1e-4)
    assert rows[0, 0] == -4.0 and rows[-1, 0] == pytest.approx(trajectories.t[-1], abs=0.13)
    np.testing.assert_allclose(rows[:3, 4], 0.02)  # on the ground at both ends
    np.testing.assert_allclose(rows[-3:, 4], 0.02)
    np.testing.assert_array_equal(rows[:, 1], np.tile(np.arange(3), steps))
    for n in range(3):
        mine = rows[rows[:, 1] == n]
        np.testing.assert_allclose(mine[:, 2:5], trajectories.ref_pos[n], atol=1e-6)
        np.testing.assert_allclose(mine[:, 5:8], trajectories.ref_vel[n], atol=1e-6)
    flown = tables.setpoints(trajectories, "flown", rate_hz=100.0)
    np.testing.assert_allclose(flown[flown[:, 1] == 2][:, 2:5], trajectories.pos[2], atol=1e-9)
    with pytest.raises(ExportError, match="unknown source 'dense'"):
        tables.setpoints(trajectories, "dense")


def test_light_cue_table_replays_the_track_from_the_take_off(tmp_path):
    track = light_track(beats_analysis(6.0), 4)
    path = tables.write_light_cues(track, tmp_path / "lights.csv", start_s=-3.5)
    assert path.read_text().splitlines()[0] == "t,drone,r,g,b"
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    expected = track.as_uint8()
    for n in range(4):
        mine = rows[rows[:, 1] == n]
        index = np.searchsorted(mine[:, 0], track.t + 1e-6, side="right") - 1
        np.testing.assert_array_equal(mine[index, 2:5], expected[n])
    assert rows.shape[0] < 4 * track.t.size  # only changes are listed
    first = rows[rows[:, 0] == -3.5]  # every drone's first colour, cued at the take-off
    np.testing.assert_array_equal(first[:, 1], np.arange(4))
    np.testing.assert_array_equal(first[:, 2:5], expected[:, 0])


def test_export_all_writes_the_chosen_formats(show, tmp_path, song):
    trajectories, config = show
    reports = []
    written = export_all(tmp_path / "out", trajectories, config, analysis=beats_analysis(12.0),
                         audio_path=song, formats=["setpoints", "lights", "skyc", "crazyswarm"],
                         progress=lambda fraction, message: reports.append(fraction))
    assert sorted(written) == ["crazyswarm", "lights", "setpoints", "skyc"]
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["crazyswarm", "lights.csv", "setpoints.csv", "show.skyc"]
    assert all(p.exists() for paths in written.values() for p in paths)
    assert reports == sorted(reports) and reports[-1] == 1.0


def test_export_all_every_format(tmp_path, song):
    short, config = ground_show(3, legs=1, leg_s=1.0, climb_s=1.0, descent_s=1.0)  # 5.5 s
    written = export_all(tmp_path, short, config, analysis=beats_analysis(2.0), audio_path=song,
                         video_size=(320, 192), video_fps=10.0)
    assert sorted(written) == sorted(FORMATS)
    assert [p.name for p in written["video"]] == ["show.mp4", "poster.png"]
    assert all(p.stat().st_size > 0 for paths in written.values() for p in paths)


def test_export_all_names_bad_requests(show, tmp_path):
    trajectories, config = show
    with pytest.raises(ExportError, match="unknown format.*'gif'.*known: crazyswarm"):
        export_all(tmp_path, trajectories, config, formats=["skyc", "gif"])
    with pytest.raises(ExportError, match="lights format needs"):
        export_all(tmp_path, trajectories, config, formats=["lights"])
    assert list(tmp_path.iterdir()) == []


def test_a_failed_skyc_write_keeps_the_previous_file(show, tmp_path, monkeypatch):
    trajectories, config = show
    path = skyc.write(trajectories, config, tmp_path / "show.skyc")
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise ValueError("light program failed")

    monkeypatch.setattr(skyc, "light_program", broken)
    with pytest.raises(ValueError, match="light program failed"):
        skyc.write(trajectories, config, path, lights=light_track(beats_analysis(12.0), 3))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show.skyc"]

"""Skybrush ``.skyc`` of ground-to-ground shows, read the way Skybrush reads it.

Each expectation names the upstream file it comes from (snapshots read while writing these;
CI has none, so the tests re-implement only the documented reading, never Skybrush's GPL code):

- skybrush-io/skybrush.js at 075249cb5ba9a3ba06829395b6c0affa293bdf93, ``packages/show-format``:
  ``src/validation.ts`` (``validateShowSpecification``: version 1, non-empty ``swarm.drones``,
  each with ``settings.trajectory``; ``environment.type`` indoor/outdoor; ``validateTrajectory``:
  version 1, non-empty ``points`` array, ``takeoffTime`` / ``landingTime`` numbers if present);
  ``src/types.ts`` (``AudioData``: ``data`` and ``mediaType: 'audio/mpeg'``, "Currently we support
  MPEG only"; segments ``takeoff`` / ``show`` / ``landing``); ``src/compiled.ts`` (the root is
  ``{$ref: 'zip:show.json'}`` and every ``$ref`` inside resolves to a member of the ZIP, as in its
  fixture ``test/fixtures/test-show-with-assets.skyc``: ``{"data": {"$ref":
  "./assets/music.mp3"}, "mediaType": "audio/mpeg"}``); ``src/trajectory.ts`` (the player shifts
  the point times by ``takeoffTime``).
- skybrush-io/skybrush-server at 254ccc05e378d9dee7ccc3e77852b90c95615857,
  ``src/flockwave/server/show/trajectory.py`` (``TrajectorySpecification``: version 1;
  ``iter_segments``: the first keyframe has no control points, each dt rounded to ms is > 0;
  ``home_position``; ``landing_height`` = ``landingHeight`` or the last point's z;
  ``takeoff_time`` = ``takeoffTime``), and ``src/flockwave/server/ext/crazyflie/driver.py``
  (``_upload_trajectory_and_fence`` sets the firmware's ``show.takeoffTime`` and
  ``show.landingHeight`` from them).
- skybrush-io/crazyflie-firmware, branch cm-develop at 02af8ac2d4e062d0395eeee0e2d80c16687f5df3,
  ``app/src/drone_show.c``: after the trajectory the drone lands to ``show.landingHeight``, and when
  that landing is over the high-level commander stops (motors off): the last point must be on
  the ground; ``app/src/preflight.c`` ``testHomePosition``: the estimate must be within 0.5 m of
  home horizontally and vertically, so home is where the drone stands (the first point).
"""

from __future__ import annotations

import base64
import json
import subprocess
import zipfile

import imageio_ffmpeg
import numpy as np
import pytest
import soundfile as sf

from ground_shows import GROUND_Z, ground_show
from swarmgpt.errors import ExportError
from swarmgpt.export import skyc
from swarmgpt.lights import light_track
from test_sim_factory import beats_analysis, circle_trajectories, config_for

RATE = 22050
ONSET_S = 0.5  # the test song is silent for this long, then a tone


@pytest.fixture(scope="module")
def show():
    return ground_show(3)


@pytest.fixture
def song(tmp_path):
    t = np.arange(int(12.0 * RATE)) / RATE
    path = tmp_path / "song.wav"
    sf.write(path, np.where(t >= ONSET_S, 0.3 * np.sin(2 * np.pi * 440 * t), 0.0), RATE)
    return path


def decode(mp3: bytes, tmp_path) -> np.ndarray:
    """Decode MPEG audio with the bundled ffmpeg to mono float samples at RATE."""
    source = tmp_path / "decoded.mp3"
    source.write_bytes(mp3)
    raw = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(source),
                          "-f", "f32le", "-ac", "1", "-ar", str(RATE), "-"],
                         capture_output=True, check=True).stdout
    return np.frombuffer(raw, dtype=np.float32)


def test_the_show_validates_as_skybrush_loads_it(show, tmp_path):
    trajectories, config = show
    path = skyc.write(trajectories, config, tmp_path / "show.skyc")
    spec = skyc.read(path).show
    assert spec["version"] == 1 and spec["environment"]["type"] in ("indoor", "outdoor")
    assert len(spec["swarm"]["drones"]) == 3
    for drone in spec["swarm"]["drones"]:
        trajectory = drone["settings"]["trajectory"]
        assert trajectory["version"] == 1 and isinstance(trajectory["points"], list) and trajectory["points"]
        assert isinstance(trajectory["takeoffTime"], float) and isinstance(trajectory["landingTime"], float)
        points = trajectory["points"]
        assert points[0][2] == []  # first keyframe: no control points
        times = [p[0] for p in points]
        assert all(round(b - a, 3) > 0 for a, b in zip(times, times[1:]))
        assert all(len(p[1]) == 3 and len(p[2]) == 2 for p in points[1:])


def test_trajectories_start_and_end_on_the_ground_on_skybrushs_clock(show, tmp_path):
    trajectories, config = show
    parsed = skyc.read(skyc.write(trajectories, config, tmp_path / "show.skyc"))
    lead = -trajectories.t[0]
    assert lead == 4.0
    for n, drone in enumerate(parsed.drones):
        trajectory = drone["trajectory"]
        points = trajectory["points"]
        # Skybrush's clock starts with the take-off: point times from 0 (takeoffTime 0).
        assert trajectory["takeoffTime"] == 0.0 and points[0][0] == 0.0
        assert points[-1][0] == pytest.approx(trajectories.t[-1] + lead)
        np.testing.assert_allclose(drone["home"], trajectories.pos[n, 0])
        np.testing.assert_allclose(points[0][1], trajectories.pos[n, 0])
        assert drone["home"][2] == pytest.approx(GROUND_Z)
        # The firmware's landing height is the last point's: on the ground.
        assert points[-1][1][2] == pytest.approx(GROUND_Z) and drone["landAt"] == points[-1][1]
        # Touchdown: the show's, 0.5 s before the trajectory ends resting on the floor.
        assert trajectory["landingTime"] == trajectories.phases[3] + lead == trajectories.t[-1] - 0.5 + lead
    flown = parsed.positions(trajectories.t + lead)
    assert np.linalg.norm(flown - trajectories.pos, axis=-1).max() < 0.005


def test_the_song_is_mpeg_audio_in_the_archive_and_starts_on_beat_0(show, tmp_path, song):
    trajectories, config = show
    path = skyc.write(trajectories, config, tmp_path / "show.skyc", audio_path=song)
    parsed = skyc.read(path)
    audio = parsed.show["media"]["audio"]
    assert audio["mediaType"] == "audio/mpeg" and audio["filename"] == "song.wav"
    member = audio["data"]["$ref"]
    assert member.startswith("./") and member[2:] in parsed.members
    with zipfile.ZipFile(path) as archive:
        assert archive.read(member[2:]) == parsed.audio
    assert parsed.audio[:3] == b"ID3" or parsed.audio[0] == 0xFF  # an MPEG stream
    samples = decode(parsed.audio, tmp_path)
    onset = np.flatnonzero(np.abs(samples) > 0.05)[0] / RATE
    # The show clock starts 4 s before beat 0 (song time 0): the song is delayed by as much.
    assert onset == pytest.approx(-trajectories.t[0] + ONSET_S, abs=0.03)
    assert samples.size / RATE == pytest.approx(-trajectories.t[0] + 12.0, abs=0.1)


def test_cues_and_lights_are_on_skybrushs_clock(show, tmp_path):
    trajectories, config = show
    analysis = beats_analysis(12.0)
    track = light_track(analysis, 3)
    parsed = skyc.read(skyc.write(trajectories, config, tmp_path / "show.skyc", analysis, track))
    lead = -trajectories.t[0]
    cues = parsed.show["settings"]["cues"]["items"]
    beats = [c["time"] for c in cues if c["name"].startswith("beat ")]
    np.testing.assert_allclose(beats, analysis.beat_times + lead)
    for n in range(3):
        times, colours = parsed.lights(n)
        # The first colour shows from the take-off; the track's samples follow at song time + lead.
        assert times[0] == pytest.approx(lead + track.t[0])
        replay = np.stack([np.interp(track.t + lead, times, colours[:, c]) for c in range(3)], -1)
        assert np.abs(replay - track.as_uint8()[n]).max() <= 5
        data = base64.b64decode(parsed.drones[n]["lights"]["data"])
        assert data[0] == 0x04 and data[-1] == 0x00  # SET_COLOR first, END last


def test_segments_split_the_flight_into_take_off_show_and_landing(show, tmp_path):
    trajectories, config = show
    spec = skyc.read(skyc.write(trajectories, config, tmp_path / "show.skyc")).show
    lead = -trajectories.t[0]
    liftoff, airborne, landing, touchdown = trajectories.phases + lead
    assert spec["meta"]["segments"] == {"takeoff": [liftoff, airborne], "show": [airborne, landing],
                                        "landing": [landing, touchdown]}
    assert liftoff == 0.0


def test_a_show_that_starts_in_the_air_is_refused(tmp_path):
    air = circle_trajectories(3, duration=4.0)
    with pytest.raises(ExportError, match=r"skyc: the show starts in the air.*stop their motors"):
        skyc.write(air, config_for(air), tmp_path / "show.skyc")
    assert not (tmp_path / "show.skyc").exists()


def test_a_song_ffmpeg_cannot_read_is_named(show, tmp_path):
    trajectories, config = show
    bad = tmp_path / "song.mp3"
    bad.write_bytes(b"not audio at all")
    with pytest.raises(ExportError, match=r"skyc: ffmpeg could not encode .*song\.mp3"):
        skyc.write(trajectories, config, tmp_path / "show.skyc", audio_path=bad)
    assert not (tmp_path / "show.skyc").exists()


def test_the_reader_names_a_missing_audio_member(tmp_path):
    path = tmp_path / "show.skyc"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("show.json", json.dumps({"version": 1, "media": {"audio": {
            "data": {"$ref": "./media/gone.mp3"}, "mediaType": "audio/mpeg"}}}))
    with pytest.raises(ExportError, match="media/gone.mp3, which is not in the archive"):
        skyc.read(path)
    path.write_text("not a zip")
    with pytest.raises(ExportError, match="not a .skyc"):
        skyc.read(path)

"""The MP4 preview: h264 video with the song as AAC, drones drawn where they fly in their LED
colours, and a poster frame."""

from __future__ import annotations

import re
import subprocess

import imageio_ffmpeg
import numpy as np
import pytest
import soundfile as sf
from PIL import Image

from swarmgpt.errors import ExportError
from swarmgpt.export import video
from swarmgpt.lights import LightStyle, LightTrack
from ground_shows import ground_show
from test_sim_factory import beats_analysis, circle_trajectories, config_for

SIZE = (640, 352)
FPS = 12.0
LED = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0]])


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("video")
    trajectories = circle_trajectories(4, duration=3.0)
    config = config_for(trajectories)
    t = np.arange(76) / 25.0
    lights = LightTrack(25.0, t, np.repeat(LED[:, None, :], t.size, axis=1), LightStyle())
    rate = 22050
    song = folder / "song.wav"
    sf.write(song, 0.3 * np.sin(2 * np.pi * 330 * np.arange(int(3.0 * rate)) / rate), rate)
    info = video.write(trajectories, config, folder / "show.mp4", lights=lights,
                       analysis=beats_analysis(3.0), audio_path=song, title="test", size=SIZE,
                       fps=FPS)
    return trajectories, config, info


def test_mp4_has_h264_video_and_aac_audio_of_the_show_length(rendered):
    _, _, info = rendered
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(info.path)],
                           capture_output=True, text=True).stderr
    assert re.search(r"Video: h264.*640x352", probe)
    assert "Audio: aac" in probe
    hours, minutes, seconds = re.search(r"Duration: (\d+):(\d+):([\d.]+)", probe).groups()
    assert float(seconds) == pytest.approx(3.0, abs=0.15)
    assert info.frames == 36  # 3 s at 12 fps


def test_drones_are_drawn_where_they_fly_in_their_led_colours(rendered):
    trajectories, config, info = rendered
    reader = imageio_ffmpeg.read_frames(str(info.path))
    meta = reader.__next__()
    assert tuple(meta["size"]) == SIZE
    frames = [np.frombuffer(f, np.uint8).reshape(SIZE[1], SIZE[0], 3) for f in reader]
    assert len(frames) == info.frames
    camera = video.camera_for(config, SIZE)
    for k in (0, 18, 35):
        index = int(round(k / FPS * trajectories.rate_hz))
        pixels, _ = camera.project(trajectories.pos[:, index])
        for n, (x, y) in enumerate(pixels):
            patch = frames[k][int(y) - 1:int(y) + 2, int(x) - 1:int(x) + 2].reshape(-1, 3).astype(float)
            colour = patch.mean(axis=0)
            lit = LED[n] > 0  # every test LED leaves at least one channel dark
            # the LED's channels are clearly brighter than the others, and than the sky
            assert colour[lit].min() > colour[~lit].max() + 60, (k, n, colour)
            assert colour.max() > 150, (k, n, colour)


def test_poster_frame_is_written(rendered):
    _, _, info = rendered
    with Image.open(info.poster) as poster:
        assert poster.format == "PNG" and poster.size == SIZE


def test_bad_video_requests_are_named(tmp_path):
    trajectories = circle_trajectories(2, duration=1.0)
    config = config_for(trajectories)
    with pytest.raises(ExportError, match="multiple of 16"):
        video.write(trajectories, config, tmp_path / "a.mp4", size=(640, 360))
    with pytest.raises(ExportError, match="audio file .*missing.wav does not exist"):
        video.write(trajectories, config, tmp_path / "a.mp4", audio_path=tmp_path / "missing.wav")
    assert list(tmp_path.iterdir()) == []


def test_a_failed_render_leaves_no_partial_video(tmp_path, monkeypatch):
    trajectories = circle_trajectories(2, duration=2.0)
    config = config_for(trajectories)
    target = tmp_path / "show.mp4"
    target.write_bytes(b"previous video")
    real_frame = video._Renderer.frame

    def frame(self, k):
        if k == 5:
            raise RuntimeError("renderer crashed")
        return real_frame(self, k)

    monkeypatch.setattr(video._Renderer, "frame", frame)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        video.write(trajectories, config, target, size=(320, 192), fps=10.0)
    assert target.read_bytes() == b"previous video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["show.mp4"]


def test_the_video_covers_take_off_to_touchdown_and_the_song_starts_at_show_time_0(tmp_path):
    trajectories, config = ground_show(2, legs=1, leg_s=1.0, climb_s=1.0, descent_s=1.0)
    assert trajectories.t[0] == -2.0 and trajectories.t[-1] == 3.5
    rate = 22050
    t = np.arange(int(1.5 * rate)) / rate
    song = tmp_path / "song.wav"
    sf.write(song, np.where(t >= 0.5, 0.3 * np.sin(2 * np.pi * 440 * t), 0.0), rate)
    info = video.write(trajectories, config, tmp_path / "show.mp4", audio_path=song,
                       size=(320, 192), fps=10.0)
    assert info.frames == 55  # 5.5 s at 10 fps, from liftoff
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(info.path)],
                           capture_output=True, text=True).stderr
    _, _, seconds = re.search(r"Duration: (\d+):(\d+):([\d.]+)", probe).groups()
    assert float(seconds) == pytest.approx(5.5, abs=0.15)  # not cut at the song's end
    audio = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i", str(info.path),
                            "-vn", "-f", "f32le", "-ac", "1", "-ar", str(rate), "-"],
                           capture_output=True, check=True).stdout
    samples = np.frombuffer(audio, np.float32)
    onset = np.flatnonzero(np.abs(samples) > 0.05)[0] / rate
    assert onset == pytest.approx(2.0 + 0.5, abs=0.05)  # take-off 2 s, then the song's own 0.5 s

"""An MP4 preview of the show with the song, and a PNG poster frame.

A numpy perspective projection and PIL drawing (fast enough for 720p on two cores, unlike
matplotlib 3-D or MuJoCo's software renderer): the arena box and floor grid drawn once, then per
frame fading trails, drones as LED-coloured glowing dots (far ones first, smaller), a title,
the clock (show time: negative during the take-off), a beat indicator and a progress bar.
Frames are piped to the ffmpeg that imageio-ffmpeg bundles (h264, song muxed in as AAC). The
video covers the whole flight, take-off to touchdown; the song is delayed by the take-off
(−t[0]) and padded to the video's length, so it starts at show time 0, on beat 0.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path
from typing import Callable

import imageio_ffmpeg
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ExportError
from swarmgpt.atomic import atomic_file
from swarmgpt.export.audio import WAV, delayed_song
from swarmgpt.export.ground import song_start
from swarmgpt.lights.types import LightTrack
from swarmgpt.music.types import MusicAnalysis
from swarmgpt.safety.types import Trajectories

BACKGROUND_TOP = np.array([10, 12, 24])
BACKGROUND_BOTTOM = np.array([26, 30, 48])
EDGE = (90, 100, 130)
GRID = (45, 52, 75)
TEXT = (225, 230, 240)
DEFAULT_LED = np.array([0.9, 0.9, 1.0])
TRAIL_PIECES = 6  # a trail is drawn as this many polylines, each one shade brighter

Progress = Callable[[float, str], None]


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera looking at ``target`` from ``azimuth``/``elevation`` (rad) at
    ``distance`` (m), mapped to pixels by ``focal`` (px per unit image plane) and ``center``."""

    eye: np.ndarray
    rotation: np.ndarray  # rows: camera right, up, forward in world coordinates
    focal: float
    center: np.ndarray  # pixel of the optical axis, (2,)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 3) → pixels (..., 2) and depth (...,) along the view axis, m."""
        local = (points - self.eye) @ self.rotation.T
        depth = np.maximum(local[..., 2], 1e-3)
        pixels = self.center + self.focal * np.stack([local[..., 0], -local[..., 1]], -1) / depth[..., None]
        return pixels, depth


def camera_for(config: SwarmConfig, size: tuple[int, int], azimuth: float = np.radians(-55),
               elevation: float = np.radians(24), margin: float = 0.08) -> Camera:
    """A camera that frames the whole arena box in an image of ``size`` (width, height) px."""
    lo, hi = config.arena.lo.copy(), config.arena.hi.copy()
    lo[2] = min(lo[2], 0.0)  # show the floor
    target = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                          np.sin(elevation)])
    eye = target + direction * radius * 2.6
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rotation = np.stack([right, up, forward])
    unit = Camera(eye, rotation, 1.0, np.zeros(2))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pixels, _ = unit.project(corners)
    span = pixels.max(axis=0) - pixels.min(axis=0)
    width, height = size
    focal = float(min(width * (1 - 2 * margin) / span[0], height * (1 - 2 * margin) / span[1]))
    middle = (pixels.max(axis=0) + pixels.min(axis=0)) / 2
    return Camera(eye, rotation, focal, np.array([width / 2, height / 2]) - focal * middle)


def _background(camera: Camera, config: SwarmConfig, size: tuple[int, int]) -> Image.Image:
    width, height = size
    fade = np.linspace(0, 1, height)[:, None, None]
    pixels = (BACKGROUND_TOP * (1 - fade) + BACKGROUND_BOTTOM * fade).astype(np.uint8)
    image = Image.fromarray(np.repeat(pixels, width, axis=1), "RGB")
    draw = ImageDraw.Draw(image)
    lo, hi = config.arena.lo.copy(), config.arena.hi.copy()
    floor = min(lo[2], 0.0)
    for x in np.arange(np.ceil(lo[0]), hi[0] + 1e-9):
        a, _ = camera.project(np.array([[x, lo[1], floor], [x, hi[1], floor]]))
        draw.line([tuple(a[0]), tuple(a[1])], fill=GRID, width=1)
    for y in np.arange(np.ceil(lo[1]), hi[1] + 1e-9):
        a, _ = camera.project(np.array([[lo[0], y, floor], [hi[0], y, floor]]))
        draw.line([tuple(a[0]), tuple(a[1])], fill=GRID, width=1)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    projected, _ = camera.project(corners)
    for i in range(8):
        for j in range(i + 1, 8):
            if np.count_nonzero(corners[i] != corners[j]) == 1:  # box edges differ in one axis
                draw.line([tuple(projected[i]), tuple(projected[j])], fill=EDGE, width=2)
    return image


def _resample(t: np.ndarray, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """values (N, T, 3) at t → (N, K, 3) at ``times`` by linear interpolation."""
    return np.stack([np.stack([np.interp(times, t, v[:, k]) for k in range(3)], -1) for v in values])


class _Renderer:
    """Draws frames of one show; built once, then called per frame."""

    def __init__(self, trajectories: Trajectories, config: SwarmConfig, lights: LightTrack | None,
                 analysis: MusicAnalysis | None, size: tuple[int, int], fps: float, title: str,
                 trail_s: float):
        self.size, self.fps, self.title = size, fps, title
        self.camera = camera_for(config, size)
        self.background = _background(self.camera, config, size)
        t = np.asarray(trajectories.t, dtype=float)
        self.start, self.end = float(t[0]), float(t[-1])
        # Frame k shows time k / fps and lasts 1 / fps: the frames exactly cover the show.
        self.times = self.start + np.arange(max(1, int(np.floor((self.end - self.start) * fps + 1e-9)))) / fps
        positions = _resample(t, np.asarray(trajectories.pos, dtype=float), self.times)
        self.pixels, self.depth = self.camera.project(positions)  # (N, K, 2), (N, K)
        n = trajectories.n_drones
        self.colours = (lights.at(self.times) if lights is not None
                        else np.broadcast_to(DEFAULT_LED, (n, self.times.size, 3)))
        self.trail = max(1, int(round(trail_s * fps)))
        self.beats = np.asarray(analysis.beat_times) if analysis is not None else np.zeros(0)
        self.chords = analysis.beat_chords if analysis is not None else ()
        self.base_colour = np.asarray(self.background.getpixel((size[0] // 2, size[1] // 2)), float)
        scale = size[1] / 720
        self.dot = 7.0 * scale * float(np.median(self.depth))  # px × m: radius = dot / depth
        self.font = ImageFont.load_default(size=max(12, int(26 * scale)))
        self.small = ImageFont.load_default(size=max(10, int(18 * scale)))

    def frame(self, k: int) -> Image.Image:
        image = self.background.copy()
        draw = ImageDraw.Draw(image)
        width, height = self.size
        colour = np.clip(self.colours[:, k], 0, 1) * 255  # (N, 3)
        base = self.base_colour
        # Per-drone colours for the trail pieces (oldest first), the glow, the dot and its core.
        ages = (np.arange(TRAIL_PIECES) + 1) / TRAIL_PIECES
        trail = (base + (colour[:, None] - base) * 0.85 * ages[None, :, None]).astype(int).tolist()
        glow = (base + (colour - base) * 0.3).astype(int).tolist()
        core = (colour + (255 - colour) * 0.6).astype(int).tolist()
        dot = colour.astype(int).tolist()
        radius = self.dot / self.depth[:, k]
        first = max(0, k - self.trail)
        cuts = np.linspace(first, k, TRAIL_PIECES + 1).round().astype(int)
        for n in np.argsort(-self.depth[:, k]).tolist():  # far drones first
            path = self.pixels[n]
            for piece in range(TRAIL_PIECES):
                a, b = cuts[piece], cuts[piece + 1]
                if b > a:
                    draw.line(path[a:b + 1].ravel().tolist(), fill=tuple(trail[n][piece]), width=3)
            x, y = path[k]
            r = radius[n]
            draw.ellipse((x - 1.8 * r, y - 1.8 * r, x + 1.8 * r, y + 1.8 * r), fill=tuple(glow[n]))
            draw.ellipse((x - r, y - r, x + r, y + r), fill=tuple(dot[n]))
            draw.ellipse((x - 0.4 * r, y - 0.4 * r, x + 0.4 * r, y + 0.4 * r), fill=tuple(core[n]))
        self._overlay(draw, self.times[k], width, height)
        return image

    def _overlay(self, draw: ImageDraw.ImageDraw, now: float, width: int, height: int) -> None:
        margin = int(0.025 * height)
        draw.text((margin, margin), self.title, fill=TEXT, font=self.font)
        clock = f"{'-' if now < 0 else ''}{int(abs(now) // 60)}:{abs(now) % 60:04.1f}"
        draw.text((width - margin, margin), clock, fill=TEXT, font=self.font, anchor="ra")
        bar_y = height - margin
        fraction = (now - self.start) / max(self.end - self.start, 1e-9)
        draw.rectangle([margin, bar_y - 6, width - margin, bar_y], fill=(50, 56, 80))
        draw.rectangle([margin, bar_y - 6, margin + (width - 2 * margin) * fraction, bar_y],
                       fill=(120, 170, 255))
        if self.beats.size:
            last = int(np.searchsorted(self.beats, now, side="right")) - 1
            since = now - self.beats[last] if last >= 0 else np.inf
            glow = float(np.exp(-since / 0.12)) if np.isfinite(since) else 0.0
            level = int(60 + 195 * glow)
            cx, cy, r = margin + 14, bar_y - 30, 10 + 6 * glow
            draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=(level, level, int(level * 0.6)))
            label = f"beat {last + 1}" + (f"  {self.chords[last]}" if last >= 0 and self.chords else "")
            draw.text((cx + 26, cy), label, fill=TEXT, font=self.small, anchor="lm")


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """What :func:`write` made: the MP4 and poster paths, frames, size, fps and render time."""

    path: Path
    poster: Path
    frames: int
    size: tuple[int, int]
    fps: float
    render_s: float


def write(trajectories: Trajectories, config: SwarmConfig, path: Path, poster: Path | None = None,
          lights: LightTrack | None = None, analysis: MusicAnalysis | None = None,
          audio_path: Path | None = None, title: str = "swarmgpt", size: tuple[int, int] = (1280, 720),
          fps: float = 24.0, trail_s: float = 1.5, progress: Progress | None = None) -> VideoInfo:
    """Render the show to an MP4 (h264, the song as AAC) and a PNG poster, both atomically.

    Args:
        trajectories: the show to draw (dense positions).
        config: the swarm (its arena frames the view).
        path: the MP4 to write; ``poster`` the PNG (default: ``path`` with ``.png``).
        lights: LED colours of the drones (default: white).
        analysis: beats and chords for the beat indicator (optional).
        audio_path: the song to mux in (optional): it starts at show time 0 and is cut or padded
            with silence to the video's length.
        title, size (width, height; multiples of 16), fps, trail_s: the look.
        progress: ``progress(fraction, message)`` every few seconds of show.

    Raises:
        ExportError: a missing audio file, a bad size, or a failed encode.
    """
    if not fps > 0:
        raise ExportError(f"video: fps must be positive, got {fps}")
    if size[0] % 16 or size[1] % 16 or min(size) < 64:
        raise ExportError(f"video: size {size} must be at least 64 px and a multiple of 16")
    if audio_path is not None and not Path(audio_path).is_file():
        raise ExportError(f"video: audio file {audio_path} does not exist")
    if lights is not None and lights.n_drones != trajectories.n_drones:
        raise ExportError(f"video: the light track has {lights.n_drones} drones, the show "
                          f"{trajectories.n_drones}")
    started = time.perf_counter()
    renderer = _Renderer(trajectories, config, lights, analysis, size, fps, title, trail_s)
    path = Path(path)
    poster = Path(poster) if poster is not None else path.with_suffix(".png")
    frames = renderer.times.size
    # ultrafast: ~4 ms per 720p frame on this CPU, against ~16 ms for veryfast; ffmpeg encodes in
    # its own process while the next frame is drawn.
    output = ["-preset", "ultrafast", "-crf", "23", "-movflags", "+faststart"]
    with atomic_file(path) as tmp, tempfile.TemporaryDirectory() as scratch:
        song = None
        if audio_path is not None:
            song = delayed_song(Path(audio_path), Path(scratch) / "song.wav",
                                song_start(trajectories), WAV, frames / fps, what="video")
        writer = imageio_ffmpeg.write_frames(
            str(tmp), size, fps=fps, codec="libx264", pix_fmt_in="rgb24", quality=None,
            macro_block_size=16, ffmpeg_log_level="error", output_params=output,
            audio_path=None if song is None else str(song), audio_codec="aac")
        writer.send(None)
        try:
            for k in range(frames):
                image = renderer.frame(k).tobytes()
                try:
                    writer.send(image)
                except OSError as error:  # imageio-ffmpeg's report of a dead encoder
                    raise ExportError(f"video: ffmpeg failed: {error}") from None
                if progress is not None and (k % max(1, int(5 * fps)) == 0 or k == frames - 1):
                    progress((k + 1) / frames, f"video: frame {k + 1}/{frames}")
        finally:
            writer.close()
    poster_frame = int(np.argmax(renderer.colours.sum(axis=(0, 2)))) if lights is not None else frames // 2
    with atomic_file(poster) as tmp:
        renderer.frame(poster_frame).save(tmp, format="PNG")
    return VideoInfo(path, poster, frames, size, fps, time.perf_counter() - started)

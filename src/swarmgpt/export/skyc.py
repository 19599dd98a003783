"""Skybrush ``.skyc`` show files, written from the published structure (not from Skybrush's code).

A ``.skyc`` is a ZIP archive whose root holds ``show.json``::

    {"version": 1,
     "environment": {"type": "indoor"},
     "meta": {"title": ..., "segments": {"takeoff": [a, b], "show": [b, c], "landing": [c, d]}},
     "media": {"audio": {"data": {"$ref": "./media/song.mp3"}, "mediaType": "audio/mpeg",
                         "filename": <the song's file name>}},          # MPEG audio in the ZIP
     "settings": {"cues": {"version": 1, "items": [{"time": t, "name": ...}, ...]},
                  "validation": {"minDistance": m, "maxVelocityXY": m/s, "maxVelocityZ": m/s,
                                 "maxAltitude": m}},
     "swarm": {"drones": [{"type": "generic", "settings": {
         "name": "cf0", "home": [x, y, z], "landAt": [x, y, z],
         "trajectory": {"version": 1, "takeoffTime": 0.0, "landingTime": s,
                        "points": [[t, [x, y, z], [control points]], ...]},
         "lights": {"version": 1, "data": "<base64 light program>"}}}, ...]}}

Times. Skybrush's show clock starts at 0 and a trajectory's point times count from its
``takeoffTime`` (skybrush-server ``flockwave/server/show/trajectory.py``; skybrush.js
``show-format/src/trajectory.ts`` shifts the segments by it). swarmgpt's show time is song time,
with the take-off at t < 0, so every time is shifted by ``−t[0]``: the show clock starts when the
take-off begins, and the song is encoded with ``−t[0]`` s of silence in front, so that it still
starts on beat 0. Cues and light programs are shifted alike.

Ground to ground. ``home`` is the first point (on the ground), ``landAt`` and the last point are
on the ground: skybrush-server takes the firmware's landing height from the last point, so the
landing that follows the trajectory starts and ends on the floor.

Trajectory points are cubic Bézier segments: each point after the first carries the two inner
control points of the segment that ends there (fitted as cubic Hermite pieces matching position
and velocity of the certified trajectory at every knot, within ``tol``).

The light program uses the ledctrl bytecode Skybrush devices run: ``SET_COLOR`` (0x04) and
``FADE_TO_COLOR`` (0x08), each with r, g, b bytes and a duration in 1/50 s frames as an unsigned
LEB128 varint, then ``END`` (0x00).
"""

from __future__ import annotations

import base64
import dataclasses
import json
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ExportError
from swarmgpt.atomic import atomic_file
from swarmgpt.export import piecewise
from swarmgpt.export.audio import MP3, delayed_song
from swarmgpt.export.ground import require_ground_to_ground, song_start
from swarmgpt.lights.types import LightTrack
from swarmgpt.music.types import MusicAnalysis
from swarmgpt.safety.types import Trajectories

LIGHT_FPS = 50
AUDIO_MEMBER = "media/song.mp3"
_END, _SET_COLOR, _FADE_TO_COLOR = 0x00, 0x04, 0x08


# --- trajectories as cubic Bézier curves -------------------------------------------------------

def bezier_points(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, tol: float,
                  max_segment_s: float = 10.0) -> list:
    """Skybrush trajectory points for one drone's dense samples ``pos``/``vel`` (T, 3)."""
    pieces = piecewise.fit(t, np.stack([pos, vel]), tol, max_segment_s)
    points = [[float(pieces.start[0]), [float(v) for v in pos[0]], []]]
    for start, duration, coeffs in zip(pieces.start, pieces.duration, pieces.coeffs):
        p0, v0 = coeffs[0], coeffs[1]
        p1 = piecewise.polyval(coeffs, np.array([duration]))[0]
        v1 = piecewise.polyval(piecewise.derivative(coeffs), np.array([duration]))[0]
        controls = [p0 + v0 * duration / 3, p1 - v1 * duration / 3]
        points.append([float(start + duration), [float(v) for v in p1],
                       [[float(v) for v in c] for c in controls]])
    return points


def bezier_evaluate(points: list, times: np.ndarray) -> np.ndarray:
    """Positions (S, 3) of a Skybrush point list at ``times`` (S,), s (clamped to the ends).

    Segments with 0, 1 or 2 control points are linear, quadratic or cubic Bézier curves.
    """
    knots = np.array([p[0] for p in points])
    times = np.clip(np.asarray(times, dtype=float), knots[0], knots[-1])
    index = np.clip(np.searchsorted(knots, times, side="right"), 1, len(points) - 1)
    out = np.empty((times.size, 3))
    for k in np.unique(index):
        mask = index == k
        control = np.array([points[k - 1][1], *points[k][2], points[k][1]], dtype=float)
        s = (times[mask] - knots[k - 1]) / (knots[k] - knots[k - 1])
        out[mask] = _de_casteljau(control, s)
    return out


def _de_casteljau(control: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Bézier curve with control points (K, 3) at parameters ``s`` (S,) in [0, 1]: (S, 3)."""
    level = np.broadcast_to(control, (s.shape[0], *control.shape))
    w = s[:, None, None]
    while level.shape[1] > 1:
        level = level[:, :-1] * (1 - w) + level[:, 1:] * w
    return level[:, 0]


# --- lights as ledctrl bytecode ---------------------------------------------------------------

def _varuint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def light_program(t: np.ndarray, rgb: np.ndarray, tol: float = 4 / 255, lead_s: float = 0.0) -> bytes:
    """Bytecode for one drone's colours ``rgb`` (L, 3) in [0, 1] at ``t`` (L,), s.

    Keyframes are kept where a straight fade between them would miss a sample by more than
    ``tol``; the drone fades linearly between keyframes. The program starts ``lead_s`` seconds
    before ``t[0]`` (the take-off before the song) and shows the first colour until then.
    """
    frames = np.round((t - t[0]) * LIGHT_FPS).astype(int)
    colours = np.round(np.clip(rgb, 0, 1) * 255).astype(int)
    code = bytearray([_SET_COLOR, *colours[0], *_varuint(int(round(max(lead_s, 0.0) * LIGHT_FPS)))])
    a, last = 0, t.size - 1
    while a < last:
        b = a + 1
        while b < last:
            span = np.arange(a, b + 2)
            w = ((frames[span] - frames[a]) / max(frames[b + 1] - frames[a], 1))[:, None]
            line = colours[a] * (1 - w) + colours[b + 1] * w
            if np.abs(line - colours[span]).max() > tol * 255:
                break
            b += 1
        code += bytes([_FADE_TO_COLOR, *colours[b]]) + _varuint(int(frames[b] - frames[a]))
        a = b
    code.append(_END)
    return bytes(code)


def decode_light_program(code: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Keyframes of a program written by :func:`light_program`.

    Returns:
        time of each keyframe (K,), s from the show start; colour (K, 3) in 0..255, the drone
        fading linearly from one keyframe to the next (the first colour holds until the second
        keyframe's time, which is the first one's after a lead).
    """
    times, colours, position, clock = [], [], 0, 0
    while position < len(code) and code[position] != _END:
        op = code[position]
        if op not in (_SET_COLOR, _FADE_TO_COLOR):
            raise ExportError(f"light program: unsupported opcode 0x{op:02x} at byte {position}")
        colour = list(code[position + 1:position + 4])
        position, duration, shift = position + 4, 0, 0
        while True:
            byte = code[position]
            duration |= (byte & 0x7F) << shift
            position, shift = position + 1, shift + 7
            if not byte & 0x80:
                break
        clock += duration
        times.append(clock / LIGHT_FPS)
        colours.append(colour)
    return np.array(times), np.array(colours, dtype=float)


# --- the show file ----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True, eq=False)
class SkycShow:
    """A parsed ``.skyc``: the ``show.json`` dict, the names of the archive's members, and the
    embedded audio bytes (or None)."""

    show: dict
    members: tuple[str, ...]
    audio: bytes | None

    @property
    def drones(self) -> list[dict]:
        return [d["settings"] for d in self.show["swarm"]["drones"]]

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Every drone's position at ``times`` (S,) on Skybrush's show clock (point times count
        from each trajectory's ``takeoffTime``), from its Bézier trajectory: (N, S, 3)."""
        return np.stack([bezier_evaluate(d["trajectory"]["points"],
                                         np.asarray(times) - d["trajectory"].get("takeoffTime", 0.0))
                         for d in self.drones])

    def lights(self, drone: int) -> tuple[np.ndarray, np.ndarray]:
        """Decoded light keyframes of ``drone`` (see :func:`decode_light_program`)."""
        return decode_light_program(base64.b64decode(self.drones[drone]["lights"]["data"]))


def _cues(analysis: MusicAnalysis | None, offset: float) -> list[dict]:
    if analysis is None:
        return []
    items = [{"time": float(t) + offset, "name": f"beat {i}"} for i, t in enumerate(analysis.beat_times)]
    items += [{"time": float(s.start) + offset, "name": f"section {s.label} ({s.index})"}
              for s in analysis.sections]
    return sorted(items, key=lambda c: c["time"])


def _segments(trajectories: Trajectories, offset: float) -> dict[str, list[float]]:
    """Skybrush's show segments on its clock: take-off, show and landing."""
    liftoff, airborne, landing, touchdown = (float(v) + offset for v in trajectories.phases)
    return {"takeoff": [liftoff, airborne], "show": [airborne, landing], "landing": [landing, touchdown]}


def write(trajectories: Trajectories, config: SwarmConfig, path: Path,
          analysis: MusicAnalysis | None = None, lights: LightTrack | None = None,
          audio_path: Path | None = None, title: str = "swarmgpt show",
          tol: float = 0.005) -> Path:
    """Write a Skybrush ``.skyc`` (atomically) and return its path.

    Args:
        trajectories: the certified show, starting and ending on the ground.
        config: the swarm: validation limits; its arena's floor is the ground.
        path: the file to write.
        analysis: beats and sections become cues (optional).
        lights: each drone's LED track becomes its light program (optional).
        audio_path: the song, embedded as MP3 (optional; any format ffmpeg reads).
        title: the show's title.
        tol: largest distance between the Bézier curves and the dense trajectory, m.

    Raises:
        ExportError: a swarm-size mismatch, a show that starts or ends in the air, or a missing
            or unreadable audio file.
    """
    if trajectories.n_drones != config.n_drones:
        raise ExportError(f"skyc: trajectories have {trajectories.n_drones} drones, the config "
                          f"{config.n_drones}")
    if lights is not None and lights.n_drones != trajectories.n_drones:
        raise ExportError(f"skyc: the light track has {lights.n_drones} drones, the show "
                          f"{trajectories.n_drones}")
    if audio_path is not None and not Path(audio_path).is_file():
        raise ExportError(f"skyc: audio file {audio_path} does not exist")
    require_ground_to_ground(trajectories, config, "skyc")
    t = np.asarray(trajectories.t, dtype=float)
    offset = song_start(trajectories)  # show time + offset = Skybrush's clock
    clock = t + offset
    drones = []
    for n in range(trajectories.n_drones):
        pos = trajectories.pos[n]
        points = bezier_points(clock, pos, trajectories.vel[n], tol)
        settings = {"name": f"cf{n}", "home": points[0][1], "landAt": points[-1][1],
                    "trajectory": {"version": 1, "takeoffTime": 0.0,
                                   "landingTime": float(trajectories.phases[3]) + offset,
                                   "points": points}}
        if lights is not None:
            program = light_program(lights.t, lights.rgb[n], lead_s=float(lights.t[0]) + offset)
            settings["lights"] = {"version": 1, "data": base64.b64encode(program).decode("ascii")}
        drones.append({"type": "generic", "settings": settings})
    show = {
        "version": 1,
        "environment": {"type": "indoor"},
        "meta": {"title": title, "segments": _segments(trajectories, offset)},
        "settings": {
            "cues": {"version": 1, "items": _cues(analysis, offset)},
            "validation": {"minDistance": float(2 * min(config.radii)),
                           "maxVelocityXY": float(config.limits.v_max),
                           "maxVelocityZ": float(config.limits.v_max),
                           "maxAltitude": float(config.arena.max[2])}},
        "swarm": {"drones": drones},
    }
    if audio_path is not None:
        show["media"] = {"audio": {"data": {"$ref": f"./{AUDIO_MEMBER}"}, "mediaType": "audio/mpeg",
                                   "filename": Path(audio_path).name}}
    with atomic_file(Path(path)) as tmp, tempfile.TemporaryDirectory() as scratch:
        song = Path(scratch) / "song.mp3"
        if audio_path is not None:
            delayed_song(Path(audio_path), song, offset, MP3, what="skyc")
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("show.json", json.dumps(show, allow_nan=False))
            if audio_path is not None:
                archive.write(song, AUDIO_MEMBER, compress_type=zipfile.ZIP_STORED)
    return Path(path)


def _member(reference: object) -> str | None:
    """The archive member a ``{"$ref": "./path"}`` in show.json names (None for anything else)."""
    if isinstance(reference, dict) and isinstance(reference.get("$ref"), str):
        return reference["$ref"].removeprefix("./").split("#")[0]
    return None


def read(path: Path) -> SkycShow:
    """Parse a ``.skyc`` written by :func:`write` (or any archive of that structure).

    Raises:
        ExportError: not a ZIP, no ``show.json`` at the root, an unsupported version, or an
            audio reference to a member that is not in the archive.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            members = tuple(archive.namelist())
            if "show.json" not in members:
                raise ExportError(f"{path}: no show.json at the root of the archive")
            show = json.loads(archive.read("show.json"))
            member = _member(show.get("media", {}).get("audio", {}).get("data"))
            if member is not None and member not in members:
                raise ExportError(f"{path}: media.audio refers to {member}, which is not in the archive")
            audio = archive.read(member) if member is not None else None
    except zipfile.BadZipFile:
        raise ExportError(f"{path}: not a .skyc (ZIP) file") from None
    if show.get("version") != 1:
        raise ExportError(f"{path}: unsupported show.json version {show.get('version')!r}")
    return SkycShow(show, members, audio)

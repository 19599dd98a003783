"""What the browser's 3-D preview needs, shaped from a loaded :class:`~swarmgpt.show.Show`, in a
compact binary form that a 1000-drone, 3-minute show sends in a few megabytes.

Pure data shaping: resampling, the closest pair and deviations over time for the plots. The
verdict shown in the page is always the saved certificate's, never recomputed here; the curves
computed here only show *when* things happen.

Container (``swarmgpt.preview/2``; little-endian; sent gzip-compressed)::

    b"SWPV"  uint32 H  header (H bytes of UTF-8 JSON, space-padded to a multiple of 4)  arrays

The header (SI units: s, m)::

    {"format": "swarmgpt.preview/2", "version": 2, "t0": -4.0, "t_end": 75.2, "rate_hz": 25.0,
     "song_duration": 69.1, "phases": [liftoff, airborne, landing, touchdown] or null,
     "n_drones": N, "n_frames": K,            # frame k is at t0 + k / rate_hz
     "arena": {"min", "max"}, "radii": [rx, ry, rz],
     "beats": [{"time", "chord", "bar"}], "sections": [{"start", "end", "label"}],
     "chords": [{"start", "end", "label"}],   # runs of equal per-beat chords
     "fallbacks": [{"time", "drones"}],       # filter steps that needed a fallback
     "certificate": SafetyReport.to_dict(), "offending_pairs": [{"drones", "t_start", "t_end",
                                                                "value", "message"}],
     "arrays": {name: {"offset", "bytes", "dtype", "shape", "encoding", ...}}}

The arrays (offsets from the start of the container, each 4-byte aligned):

- ``positions`` (K, N, 3): positions on a grid of ``step`` = 1 mm from ``origin`` (m), as
  int32 second differences along frames (``encoding: "delta2"``: two running sums give the
  grid indices back exactly), stored as 4 byte planes (``"planes"``: all lowest bytes, then the
  next ...). Smooth flight has tiny second differences, which compress to a few bits each.
- ``colors`` (K, N, 3): LED colours 0..255 as uint8 differences along frames modulo 256
  (``encoding: "delta1"``).
- ``min_scaled_distance``, ``deviation_max_m``, ``deviation_mean_m`` (K,): float32 per frame,
  NaN where there is nothing to measure (one drone has no pairs).
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from swarmgpt import __version__, pipeline
from swarmgpt.atomic import write_atomic
from swarmgpt.show import Show, load_show

log = logging.getLogger(__name__)

FORMAT = "swarmgpt.preview/2"
MAGIC = b"SWPV"
PREVIEW_RATE_HZ = 25.0
#: Grid of the positions sent to the browser, m: far below what a drone's drawn size shows.
POSITION_STEP_M = 0.001
#: The plot curves use every flown sample while drones × samples stay under this, else one
#: sample per frame (a 1000-drone, 3-minute show), so the page is ready in seconds.
DENSE_SAMPLE_BUDGET = 4_000_000
#: Samples per closest-pair chunk, bounding memory to ~(chunk · N) numbers.
_CHUNK_ELEMENTS = 2_000_000
#: Sorting direction of the closest-pair sweep: generic, so formations on a grid do not tie.
_SWEEP = np.array([0.8017, 0.5345, 0.2673])


def resample(t_src: np.ndarray, values: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Linear interpolation of per-drone samples onto other times (clamped at the ends).

    Args:
        t_src: increasing sample times, shape (T,), s.
        values: samples, shape (N, T, 3).
        t_dst: wanted times, shape (K,), s.

    Returns:
        shape (N, K, 3).
    """
    t_src = np.asarray(t_src, dtype=float)
    if t_src.size == 1:
        return np.repeat(values[:, :1], len(t_dst), axis=1)
    t_dst = np.clip(np.asarray(t_dst, dtype=float), t_src[0], t_src[-1])
    right = np.clip(np.searchsorted(t_src, t_dst, side="right"), 1, t_src.size - 1)
    left = right - 1
    weight = ((t_dst - t_src[left]) / (t_src[right] - t_src[left]))[None, :, None]
    return values[:, left] * (1.0 - weight) + values[:, right] * weight


def window_reduce(values: np.ndarray, t: np.ndarray, rate_hz: float, n_frames: int,
                  how: str, t0: float = 0.0) -> np.ndarray:
    """Reduce dense samples to frames at ``t0 + k / rate_hz``: frame k takes the samples with
    ``floor((t − t0) · rate_hz + ½) == k``, i.e. those in [t_k − ½Δ, t_k + ½Δ).

    Args:
        values: dense series, shape (T,).
        t: its times, shape (T,), s, increasing, from ``t0``.
        rate_hz: frame rate, Hz.
        n_frames: number of frames K.
        how: ``"min"``, ``"max"`` or ``"mean"``.
        t0: time of frame 0, s.

    Returns:
        shape (K,); a frame with no sample inside takes the nearest later sample.
    """
    frame = np.clip(np.floor((t - t0) * rate_hz + 0.5).astype(int), 0, n_frames - 1)
    if how == "mean":
        total = np.bincount(frame, weights=values, minlength=n_frames)
        count = np.bincount(frame, minlength=n_frames)
        out = np.divide(total, count, out=np.full(n_frames, np.nan), where=count > 0)
    else:
        fill, reduce = (np.inf, np.minimum) if how == "min" else (-np.inf, np.maximum)
        out = np.full(n_frames, fill)
        reduce.at(out, frame, values)
        out[np.bincount(frame, minlength=n_frames) == 0] = np.nan
    missing = np.isnan(out)
    if missing.any():
        wanted = t0 + np.flatnonzero(missing) / rate_hz
        nearest = np.clip(np.searchsorted(t, wanted), 0, t.size - 1)
        out[missing] = values[nearest]
    return out


def closest_pair_distance(pos: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Smallest distance over all drone pairs at every sample, ``min ‖(p_i − p_j) / scale‖``.

    Exact, without visiting every pair: per sample, drones sorted along a direction; the pairs
    m places apart in that order are measured all at once, for m = 1, 2, … until even the
    smallest gap along the direction at offset m exceeds the closest pair found (|Δ along| ≤
    ‖Δ‖, and gaps only grow with m) — a few dozen offsets in a swarm, not N.

    Args:
        pos: positions, shape (N, T, 3), m.
        scale: per-axis divisor, shape (3,): Θ for the scaled distance (safe iff ≥ 1).

    Returns:
        shape (T,); +inf for one drone.
    """
    n, t_count, _ = pos.shape
    out = np.full(t_count, np.inf)
    if n < 2:
        return out
    chunk = max(1, _CHUNK_ELEMENTS // n)
    for start in range(0, t_count, chunk):
        q = np.swapaxes(pos[:, start:start + chunk], 0, 1) / scale  # (C, N, 3)
        along = q @ _SWEEP
        order = np.argsort(along, axis=1)
        q = np.take_along_axis(q, order[..., None], axis=1)
        along = np.take_along_axis(along, order, axis=1)
        best_squared = np.full(q.shape[0], np.inf)
        for offset in range(1, n):
            gap = (along[:, offset:] - along[:, :-offset]).min(axis=1)
            live = np.flatnonzero(gap * gap <= best_squared)  # samples where offset m can still win
            if live.size == 0:
                break
            diff = q[live, offset:] - q[live, :-offset]
            closest = np.einsum("cni,cni->cn", diff, diff).min(axis=1)
            best_squared[live] = np.minimum(best_squared[live], closest)
        out[start:start + chunk] = np.sqrt(best_squared)
    return out


def _chord_runs(beat_times: np.ndarray, chords: tuple[str, ...], end_time: float) -> list[dict[str, Any]]:
    runs: list[dict[str, Any]] = []
    for index, label in enumerate(chords):
        end = float(beat_times[index + 1]) if index + 1 < len(chords) else end_time
        if runs and runs[-1]["label"] == label:
            runs[-1]["end"] = end
        else:
            runs.append({"start": float(beat_times[index]), "end": end, "label": label})
    return runs


def frame_times(t_first: float, t_last: float, rate_hz: float) -> np.ndarray:
    """Frame times on the song's clock, ``k / rate_hz`` from the first one at or before
    ``t_first`` (take-off may start before the song) to the first at or after ``t_last``, s."""
    k0 = int(np.floor(t_first * rate_hz + 1e-9))
    k1 = int(np.ceil(t_last * rate_hz - 1e-9))
    return np.arange(k0, k1 + 1) / rate_hz


def preview_arrays(show: Show, rate_hz: float = PREVIEW_RATE_HZ) -> dict[str, Any]:
    """Everything the viewer draws for the show's current version, as arrays and metadata.

    Returns:
        the header fields of the module docstring (without ``arrays``), plus ``times`` (K,) s,
        ``positions`` (K, N, 3) m, ``colors`` (K, N, 3) 0..1 and the three curves (K,).
    """
    version = show.current
    flown = version.trajectories
    analysis = show.analysis
    times = frame_times(float(flown.t[0]), max(float(flown.t[-1]), float(analysis.duration)), rate_hz)
    t0 = float(times[0])
    positions = resample(flown.t, flown.pos, times)  # (N, K, 3)
    colors = pipeline.show_lights(show, rate_hz=rate_hz).at(times)  # (N, K, 3)

    # The curves: every flown sample where that is cheap, else the frames themselves.
    dense = flown.n_drones * flown.t.size <= DENSE_SAMPLE_BUDGET
    sample_t = flown.t if dense else times
    sample_pos = flown.pos if dense else positions
    designed = resample(version.reference.t, version.reference.pos, sample_t)
    deviation = np.linalg.norm(sample_pos - designed, axis=-1)  # (N, S)
    scaled = closest_pair_distance(sample_pos, show.config.theta)

    def per_frame(values: np.ndarray, how: str) -> np.ndarray:
        return window_reduce(values, sample_t, rate_hz, times.size, how, t0)

    steps = np.flatnonzero(flown.fallback.max(axis=1) > 0)
    step_t0 = float(flown.t[0])
    fallbacks = [{"time": round(step_t0 + float(s / flown.control_rate_hz), 3),
                  "drones": np.flatnonzero(flown.fallback[s] > 0).tolist()} for s in steps]
    offending = [{"drones": list(v.drones), "t_start": v.t_start, "t_end": v.t_end,
                  "value": v.value, "message": v.message}
                 for v in version.report.violations if v.kind == "collision"]
    phases = getattr(flown, "phases", None)
    bar_phase = analysis.downbeat_phase % analysis.beats_per_bar
    return {
        "format": FORMAT,
        "version": version.number,
        "t0": t0,
        "t_end": float(times[-1]),
        "rate_hz": float(rate_hz),
        "song_duration": float(analysis.duration),
        "phases": None if phases is None else [float(p) for p in phases],
        "n_drones": flown.n_drones,
        "n_frames": int(times.size),
        "arena": {"min": list(show.config.arena.min), "max": list(show.config.arena.max)},
        "radii": list(show.config.radii),
        "beats": [{"time": float(t), "chord": c,
                   "bar": bool(i % analysis.beats_per_bar == bar_phase)}
                  for i, (t, c) in enumerate(zip(analysis.beat_times, analysis.beat_chords))],
        "sections": [{"start": s.start, "end": s.end, "label": s.label} for s in analysis.sections],
        "chords": _chord_runs(analysis.beat_times, analysis.beat_chords, float(analysis.duration)),
        "fallbacks": fallbacks,
        "certificate": version.report.to_dict(),
        "offending_pairs": offending,
        "times": times,
        "positions": positions.transpose(1, 0, 2),
        "colors": colors.transpose(1, 0, 2),
        "min_scaled_distance": per_frame(scaled, "min"),
        "deviation_max_m": per_frame(deviation.max(axis=0), "max"),
        "deviation_mean_m": per_frame(deviation.mean(axis=0), "mean"),
    }


CURVES = ("min_scaled_distance", "deviation_max_m", "deviation_mean_m")


def _byte_planes(values: np.ndarray) -> bytes:
    """int32 values as 4 planes: every lowest byte, then every next one (compresses well)."""
    return np.ascontiguousarray(values.astype("<i4").view(np.uint8).reshape(-1, 4).T).tobytes()


def encode(arrays: dict[str, Any]) -> bytes:
    """The binary container (module docstring) of :func:`preview_arrays`' result."""
    positions = np.asarray(arrays["positions"], dtype=float)  # (K, N, 3)
    origin = np.floor(positions.min(axis=(0, 1)) / POSITION_STEP_M) * POSITION_STEP_M \
        if positions.size else np.zeros(3)
    grid = np.round((positions - origin) / POSITION_STEP_M).astype(np.int64)
    # Each diff keeps its first row (prepend 0): two running sums give the grid back exactly.
    second = np.diff(np.diff(grid, axis=0, prepend=0), axis=0, prepend=0)
    colours = np.round(np.clip(np.asarray(arrays["colors"]), 0.0, 1.0) * 255).astype(np.uint8)
    colour_steps = np.diff(colours, axis=0, prepend=np.zeros_like(colours[:1]))  # wraps mod 256

    blobs: list[tuple[str, dict[str, Any], bytes]] = [
        ("positions", {"dtype": "int32", "shape": list(positions.shape), "encoding": "delta2",
                       "layout": "planes", "origin": [float(o) for o in origin],
                       "step": POSITION_STEP_M}, _byte_planes(second)),
        ("colors", {"dtype": "uint8", "shape": list(colours.shape), "encoding": "delta1"},
         colour_steps.tobytes()),
    ]
    for name in CURVES:
        curve = np.asarray(arrays[name], dtype="<f4")
        curve = np.where(np.isfinite(curve), curve, np.float32(np.nan))
        blobs.append((name, {"dtype": "float32", "shape": [curve.size], "encoding": "raw"},
                      curve.tobytes()))

    header = {k: v for k, v in arrays.items() if k not in ("times", "positions", "colors", *CURVES)}
    header["arrays"] = {}
    # Offsets depend on the header's length, which depends on the offsets: lay out twice.
    for _ in range(2):
        text = json.dumps(header, allow_nan=False).encode()
        header_bytes = text + b" " * (-len(text) % 4)
        offset = 8 + len(header_bytes)
        layout = {}
        for name, meta, data in blobs:
            layout[name] = {**meta, "offset": offset, "bytes": len(data)}
            offset += len(data) + (-len(data) % 4)
        header["arrays"] = layout
    text = json.dumps(header, allow_nan=False).encode()
    header_bytes = text + b" " * (-len(text) % 4)
    parts = [MAGIC, np.uint32(len(header_bytes)).tobytes(), header_bytes]
    for _, _, data in blobs:
        parts += [data, b"\0" * (-len(data) % 4)]
    return b"".join(parts)


def decode(data: bytes) -> dict[str, Any]:
    """The header and arrays of a container (what the browser does, for tests and tools).

    Returns:
        the header, with ``positions`` (K, N, 3) m, ``colors`` (K, N, 3) uint8 and the curves
        (K,) as arrays.
    """
    if data[:4] != MAGIC:
        raise ValueError("not a swarmgpt preview")
    length = int(np.frombuffer(data[4:8], "<u4")[0])
    header = json.loads(data[8:8 + length])
    out = dict(header)
    for name, meta in header["arrays"].items():
        raw = np.frombuffer(data, np.uint8, meta["bytes"], meta["offset"])
        shape = meta["shape"]
        if meta["encoding"] == "delta2":
            count = int(np.prod(shape))
            second = raw.reshape(4, count).T.copy().view("<i4").reshape(shape).astype(np.int64)
            grid = np.cumsum(np.cumsum(second, axis=0), axis=0)
            out[name] = np.asarray(meta["origin"]) + grid * meta["step"]
        elif meta["encoding"] == "delta1":
            out[name] = np.cumsum(raw.reshape(shape), axis=0, dtype=np.uint8)
        else:
            out[name] = raw.view("<f4").reshape(shape)
    return out


def compress(data: bytes) -> bytes:
    """gzip, as sent on the wire (``Content-Encoding: gzip``)."""
    return gzip.compress(data, compresslevel=6, mtime=0)


# --- the stored preview of a version -------------------------------------------------------

def locate(folder: Path, version: int | None = None) -> tuple[Path, str, int]:
    """The version's folder, its preview key and its number, from the manifest alone.

    The key is made of the files the preview is made from (their sizes and times) and this
    module's format, so a replaced, re-made or re-certified version gets a new one.
    """
    from swarmgpt.web.library import NotFoundError

    folder = Path(folder)
    try:
        manifest = json.loads((folder / "show.json").read_text())
        number = int(version if version is not None else manifest["current_version"])
        entry = next((e for e in manifest["versions"] if e["version"] == number), None)
        if entry is None:
            known = ", ".join(str(e["version"]) for e in manifest["versions"])
            raise NotFoundError(f"version {number}: no such version (versions: {known})")
        vdir = folder / "versions" / entry["dir"]
        sources = [folder / manifest[k] for k in ("config", "analysis", "song")] + \
                  [vdir / n for n in ("choreography.json", "reference.npz", "trajectories.npz",
                                      "certificate.json")]
        stamp = [FORMAT, PREVIEW_RATE_HZ, __version__]
        for path in sources:
            info = path.stat()
            stamp.append((path.name, info.st_size, info.st_mtime_ns))
    except (OSError, ValueError, KeyError, TypeError):
        load_show(folder, version)  # says what is wrong with the folder
        raise
    return vdir, hashlib.sha256(json.dumps(stamp).encode()).hexdigest()[:20], number


def version_summary(show: Show) -> dict[str, Any]:
    """What the page shows of a show beside the 3-D view: versions (each with its "asked ->
    got" brief where known), the conversation, the current certificate (``safe`` to fly and
    ``on_beat``) and the filter's notes (what it changed, why drones collided)."""
    from swarmgpt.safety.hints import filter_notes

    # The brief says what was asked and what the version got; shows made before it have none.
    current_brief = getattr(show.current, "brief", None)
    versions = [{**entry, "brief": current_brief if entry["version"] == show.current.number
                 else entry.get("brief")} for entry in show.versions]
    trajectories = show.current.trajectories
    return {"song": show.title, "duration": show.analysis.duration,
            "tempo_bpm": show.analysis.tempo_bpm, "n_beats": show.analysis.n_beats,
            "n_drones": show.config.n_drones, "current_version": show.current.number,
            "phases": None if getattr(trajectories, "phases", None) is None
            else [float(p) for p in trajectories.phases],
            "versions": versions, "conversation": list(show.conversation),
            "brief": current_brief,
            "certificate": show.current.report.to_dict(),
            "filter_hints": filter_notes(trajectories, show.current.report, show.config)}


def stored_summary(folder: Path, loaded: Show | None = None) -> dict[str, Any]:
    """:func:`version_summary` of the show's current state, kept beside its preview
    (``.summary-<key>.json``, the key also covering the manifest, which every change of the
    show rewrites), so that opening a big show does not load its trajectories again.

    Args:
        folder: the show folder.
        loaded: the show as just saved, when the caller has it.
    """
    folder = Path(folder)
    vdir, key, number = locate(folder)
    info = (folder / "show.json").stat()
    stamp = [key, info.st_size, info.st_mtime_ns]
    stored = vdir / f".summary-{hashlib.sha256(json.dumps(stamp).encode()).hexdigest()[:20]}.json"
    with contextlib.suppress(OSError, ValueError):
        return json.loads(stored.read_text())
    show = loaded if loaded is not None and loaded.current.number == number else load_show(folder)
    summary = version_summary(show)
    try:
        for old in vdir.glob(".summary-*.json"):
            old.unlink(missing_ok=True)
        write_atomic(stored, json.dumps(summary))
    except OSError as exc:
        log.info("summary not stored in %s: %s", vdir, exc)
    return summary


def stored_path(vdir: Path, key: str) -> Path:
    """Where a version keeps its preview: hidden, so downloads and listings leave it out."""
    return vdir / f".preview-{key}.bin.gz"


def stored_preview(folder: Path, version: int | None = None,
                   loaded: Show | None = None) -> tuple[bytes, str, int]:
    """(gzip-compressed preview, its key, the version number) of a saved show's version: read
    when the version folder has it, else built and written there (the CLI does this when it
    saves a version, so the web app opens even a big show at once).

    Args:
        folder: the show folder.
        version: the version; None is the current one.
        loaded: the show as just saved, when the caller has it (a big show takes seconds to
            load); used only if its current version is the one asked for.

    A read-only folder keeps the preview in the caller's hands only.
    """
    vdir, key, number = locate(folder, version)
    stored = stored_path(vdir, key)
    if stored.is_file():
        return stored.read_bytes(), key, number
    show = loaded if loaded is not None and loaded.current.number == number else load_show(folder, number)
    data = compress(encode(preview_arrays(show)))
    try:
        for old in vdir.glob(".preview-*.bin.gz"):
            old.unlink(missing_ok=True)
        write_atomic(stored, data)
    except OSError as exc:
        log.info("preview not stored in %s: %s", vdir, exc)
    return data, key, number

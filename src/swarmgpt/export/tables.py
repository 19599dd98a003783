"""Plain CSV tables: full-state setpoints for streaming, and the LED cue table."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Literal

import numpy as np

from swarmgpt.errors import ExportError
from swarmgpt.atomic import write_atomic
from swarmgpt.lights.types import LightTrack
from swarmgpt.safety.types import Trajectories

SETPOINT_HEADER = "t,drone,x,y,z,vx,vy,vz,ax,ay,az,yaw"
LIGHT_HEADER = "t,drone,r,g,b"


def _table(header: str, columns: list[np.ndarray], formats: list[str]) -> str:
    buffer = io.StringIO()
    np.savetxt(buffer, np.column_stack(columns), fmt=formats, delimiter=",", header=header,
               comments="")
    return buffer.getvalue()


def setpoints(trajectories: Trajectories, source: Literal["reference", "flown"] = "reference",
              rate_hz: float | None = None) -> np.ndarray:
    """Setpoint rows ``[t, drone, x, y, z, vx, vy, vz, ax, ay, az, yaw]``, time-major.

    ``reference``: what the filter sends each drone's controller at the control rate: p_ref and
    v_ref, with zero acceleration feed-forward (the closed-loop model the filter certified takes
    only [p_ref, v_ref]). ``flown``: the dense flown states p, v, a, resampled at ``rate_hz``
    (default: the control rate). Both cover the whole flight, from ``t[0]`` (the take-off, at
    t < 0 for a ground-to-ground show; show time is song time) to the touchdown. Yaw is 0.

    Returns:
        shape (S · N, 12); SI units.
    """
    if source == "reference":
        pos, vel = np.asarray(trajectories.ref_pos), np.asarray(trajectories.ref_vel)
        acc = np.zeros_like(pos)
        t = float(trajectories.t[0]) + np.arange(pos.shape[1]) / trajectories.control_rate_hz
    elif source == "flown":
        rate = rate_hz or trajectories.control_rate_hz
        src_t = np.asarray(trajectories.t, dtype=float)
        t = src_t[0] + np.arange(int(np.floor((src_t[-1] - src_t[0]) * rate + 1e-9)) + 1) / rate
        pos, vel, acc = (np.stack([[np.interp(t, src_t, v[n, :, k]) for k in range(3)]
                                   for n in range(v.shape[0])]).transpose(0, 2, 1)
                         for v in (trajectories.pos, trajectories.vel, trajectories.acc))
    else:
        raise ExportError(f"setpoints: unknown source {source!r} (reference or flown)")
    n, s, _ = pos.shape
    rows = np.zeros((s, n, 12))
    rows[..., 0] = t[:, None]
    rows[..., 1] = np.arange(n)[None, :]
    rows[..., 2:5] = pos.transpose(1, 0, 2)
    rows[..., 5:8] = vel.transpose(1, 0, 2)
    rows[..., 8:11] = acc.transpose(1, 0, 2)
    return rows.reshape(s * n, 12)


def write_setpoints(trajectories: Trajectories, path: Path,
                    source: Literal["reference", "flown"] = "reference",
                    rate_hz: float | None = None) -> Path:
    """Write :func:`setpoints` as CSV with header ``t,drone,x,y,z,vx,vy,vz,ax,ay,az,yaw``."""
    rows = setpoints(trajectories, source, rate_hz)
    return write_atomic(path, _table(SETPOINT_HEADER, [rows[:, 0], rows[:, 1], *rows[:, 2:].T],
                                   ["%.4f", "%d"] + ["%.6f"] * 10))


def light_cues(track: LightTrack, start_s: float | None = None) -> np.ndarray:
    """Cue rows ``[t, drone, r, g, b]`` (0–255): a row whenever a drone's 8-bit colour changes
    (and at the start); each colour holds until the drone's next row. Shape (C, 5), time-major.

    ``start_s``: when the flight starts (the take-off, before the song's first sample): the
    first colours are cued from then."""
    colours = track.as_uint8()
    changed = np.ones(colours.shape[:2], bool)
    changed[:, 1:] = np.any(colours[:, 1:] != colours[:, :-1], axis=-1)
    sample, drone = np.nonzero(changed.T)
    times = track.t[sample]
    if start_s is not None:
        times = np.where(sample == 0, min(start_s, float(track.t[0])), times)
    return np.column_stack([times, drone, colours[drone, sample]])


def write_light_cues(track: LightTrack, path: Path, start_s: float | None = None) -> Path:
    """Write :func:`light_cues` as CSV with header ``t,drone,r,g,b``."""
    rows = light_cues(track, start_s)
    return write_atomic(path, _table(LIGHT_HEADER, list(rows.T), ["%.4f", "%d", "%d", "%d", "%d"]))

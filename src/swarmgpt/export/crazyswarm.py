"""Crazyswarm2 / Crazyflie export: 7th-order polynomial trajectories, ``crazyflies.yaml``, and
``fly_show.py`` that flies them from the ground and back to it.

Each drone's dense certified trajectory (take-off and landing included: it starts and ends on
the ground) becomes a piecewise degree-7 polynomial whose pieces match position, velocity,
acceleration and jerk at every join (Hermite pieces on knots chosen so that the fit stays within
``tol`` of every dense sample). Rows are written in the layout of Crazyswarm's ``uav_trajectory``
CSV: ``duration`` then 8 coefficients, lowest power first, for x, y, z and yaw, each piece in its
own local time 0..duration. Trajectories are absolute (world frame): ``relative=False``.

Uploads. The Crazyflie keeps at most 31 pieces (4096 B of 132-B poly4d pieces, firmware
``crtp_commander_high_level.c``). A show is written as *one* upload per drone whenever every
drone fits in 31 pieces at ``tol``, or at a coarser tolerance up to ``single_upload_tol``: then
nothing is uploaded in flight, which both Crazyswarm2 backends fly. Only a show that does not fit
is split into parts of at most 15 pieces whose boundaries are the same show times for every
drone, so that one broadcast ``startTrajectory`` starts each part on all drones at once, and the
next part is uploaded into the other half of the memory (piece offset 15) while one flies. That
needs the C++ server: Crazyswarm2's cflib server writes every upload at byte 0 whatever the
offset (``crazyflie_server_py/crazyflie_server.py``, the upload callback), over the part in
flight. ``CrazyswarmExport.backends`` says which backends can fly an export.

Upstream's ``Trajectory.loadcsv`` reads a file with ``np.loadtxt`` without ``ndmin=2``, so a file
with one piece cannot be read: every file holds at least two (a lone piece is cut in exact
halves).
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path
from typing import Sequence

import numpy as np

from swarmgpt.atomic import atomic_folder
from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ExportError
from swarmgpt.export import piecewise
from swarmgpt.export.ground import require_ground_to_ground, song_start
from swarmgpt.safety.types import Trajectories

DEGREE = 7
MEMORY_PIECES = 31  # uncompressed pieces in the Crazyflie's 4 kB trajectory memory
PART_PIECES = 15  # pieces per part of a show split into uploads (two parts side by side)
MIN_PIECES = 2  # upstream loadcsv cannot read a one-row file
HEADER = "duration," + "".join(f"{axis}^{k}," for axis in ("x", "y", "z", "yaw") for k in range(8))
FLY_SHOW = Path(__file__).resolve().parent.parent / "data" / "crazyswarm" / "fly_show.py"
_PART_NAME = re.compile(r"cf(\d+)_part(\d+)\.csv$")
#: Tolerances tried, as multiples of ``tol``, to fit every drone in one upload.
_COARSER = (1.0, 1.5, 2.0, 3.0, 4.0)


@dataclasses.dataclass(frozen=True)
class CrazyswarmExport:
    """What :func:`write` wrote.

    Attributes:
        folder: the folder.
        parts: every drone's part files, in flight order.
        pieces: pieces per drone (all parts).
        part_starts: show time at which each part starts, the same for every drone, shape (K,), s.
        max_fit_error_m: largest distance between the polynomials, evaluated in float32 as the
            Crazyflie does, and the dense trajectory, m.
        tol_m: the tolerance the fit was made to, m.
        start_time: show time of the first sample (the take-off begins), s.
        backends: the Crazyswarm2 server backends that can fly it ("cpp", "cflib").
    """

    folder: Path
    parts: tuple[tuple[Path, ...], ...]
    pieces: tuple[int, ...]
    part_starts: tuple[float, ...]
    max_fit_error_m: float
    tol_m: float
    start_time: float
    backends: tuple[str, ...]


def robot_name(drone: int) -> str:
    """The Crazyswarm2 robot name of drone ``drone`` (0-based, as everywhere in swarmgpt)."""
    return f"cf{drone}"


def jerk(t: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """Jerk by central differences of the acceleration, (T, 3) → (T, 3), m/s³."""
    return np.gradient(acc, t, axis=0)


def fit_drone(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, tol: float,
              max_piece_s: float = np.inf) -> piecewise.Pieces:
    """Degree-7 pieces for one drone's dense samples (each (T, 3)); see the module docstring."""
    return piecewise.fit(t, _derivatives(t, pos, vel, acc), tol, max_piece_s)


def _derivatives(t: np.ndarray, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
    return np.stack([pos, vel, acc, jerk(t, acc)])


def _at_least_two(pieces: piecewise.Pieces) -> piecewise.Pieces:
    while pieces.n_pieces < MIN_PIECES:
        pieces = piecewise.halve(pieces, int(np.argmax(pieces.duration)))
    return pieces


def split_parts(t: np.ndarray, derivatives: Sequence[np.ndarray], tol: float) -> list[list[piecewise.Pieces]]:
    """Every drone's parts of a split show, with boundaries common to all drones: each part as
    long as every drone's fit over it needs at most :data:`PART_PIECES` pieces.

    Args:
        t: sample times (T,), s; derivatives: per drone, shape (4, T, 3) (p, v, a, j).

    Returns:
        per drone, its parts in flight order (part k starts at the same time for every drone).
    """
    last, a, parts = t.size - 1, 0, [[] for _ in derivatives]

    def end_index(pieces: piecewise.Pieces) -> int:
        return min(int(np.searchsorted(t, pieces.end - 1e-9)), last)

    def head(pieces: piecewise.Pieces, count: int) -> piecewise.Pieces:
        return piecewise.Pieces(pieces.start[:count], pieces.duration[:count], pieces.coeffs[:count])

    def up_to(pieces: piecewise.Pieces, d: np.ndarray, a: int, b: int) -> piecewise.Pieces:
        """The fit over samples a..b: the greedy pieces that end by t[b], then a fit of the rest
        (the greedy fit is nearly prefix-stable, so the rest is usually one piece)."""
        keep = int(np.searchsorted(pieces.start + pieces.duration, t[b] + 1e-9))
        kept = head(pieces, keep)
        k = end_index(kept) if keep else a
        if k >= b:
            return kept
        rest = piecewise.fit(t[k:b + 1], d[:, k:b + 1], tol)
        return _concatenate([kept, rest], t[a]) if keep else rest

    while a < last:
        # A drone's fit up to b needs at most PART_PIECES pieces when b is no later than where
        # its first PART_PIECES pieces from a end.
        greedy = [piecewise.fit(t[a:], d[:, a:], tol, max_pieces=PART_PIECES) for d in derivatives]
        b = min(end_index(g) for g in greedy)
        fits = [up_to(g, d, a, b) for g, d in zip(greedy, derivatives)]
        while any(f.n_pieces > PART_PIECES for f in fits):
            b = min(end_index(head(f, PART_PIECES)) for f in fits if f.n_pieces > PART_PIECES)
            fits = [up_to(f, d, a, b) for f, d in zip(fits, derivatives)]
        for drone, fitted in zip(parts, fits):
            drone.append(_at_least_two(fitted))
        a = b
    return parts


def fit_swarm(trajectories: Trajectories, tol: float,
              single_upload_tol: float) -> tuple[list[list[piecewise.Pieces]], float]:
    """Every drone's parts (one part each when the whole show fits one upload) and the
    tolerance used; see the module docstring."""
    t = np.asarray(trajectories.t, dtype=float)
    derivatives = [_derivatives(t, trajectories.pos[n], trajectories.vel[n], trajectories.acc[n])
                   for n in range(trajectories.n_drones)]
    for scale in _COARSER:
        attempt = min(tol * scale, max(tol, single_upload_tol))
        fits = []
        for d in derivatives:  # stop at the first drone that needs more than one upload
            fits.append(piecewise.fit(t, d, attempt, max_pieces=MEMORY_PIECES + 1))
            if fits[-1].n_pieces > MEMORY_PIECES:
                break
        else:
            return [[_at_least_two(f)] for f in fits], attempt
        if attempt >= single_upload_tol:
            break
    return split_parts(t, derivatives, tol), tol


def csv_text(pieces: piecewise.Pieces) -> str:
    """The Crazyswarm CSV of ``pieces`` (degree 7, 3 axes; yaw written as 0)."""
    rows = [HEADER]
    for duration, coeffs in zip(pieces.duration, pieces.coeffs):
        values = [duration, *coeffs[:, 0], *coeffs[:, 1], *coeffs[:, 2], *np.zeros(DEGREE + 1)]
        rows.append(",".join(f"{v:.10g}" for v in values))
    return "\n".join(rows) + "\n"


def read_csv(path: Path) -> piecewise.Pieces:
    """Read one Crazyswarm CSV; pieces start at local time 0 of the file (shift them yourself).

    Raises:
        ExportError: a file that is not in the Crazyswarm layout.
    """
    lines = Path(path).read_text().splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise ExportError(f"{path}: not a Crazyswarm trajectory CSV (header {lines[:1]!r})")
    rows = np.array([[float(v) for v in line.rstrip(",").split(",")] for line in lines[1:] if line])
    if rows.ndim != 2 or rows.shape[1] != 1 + 4 * (DEGREE + 1):
        raise ExportError(f"{path}: expected {1 + 4 * (DEGREE + 1)} columns per row")
    durations = rows[:, 0]
    coeffs = rows[:, 1:1 + 3 * (DEGREE + 1)].reshape(-1, 3, DEGREE + 1).transpose(0, 2, 1)
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    return piecewise.Pieces(starts, durations, coeffs)


def _concatenate(parts: Sequence[piecewise.Pieces], start_time: float) -> piecewise.Pieces:
    durations = np.concatenate([p.duration for p in parts])
    starts = start_time + np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    return piecewise.Pieces(starts, durations, np.concatenate([p.coeffs for p in parts]))


def evaluate(csv_paths: Sequence[Path | Sequence[Path]], rate_hz: float = 100.0,
             start_time: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample written polynomials densely, e.g. to re-certify them with ``safety.certify``.

    Args:
        csv_paths: one entry per drone: its CSV, or its part CSVs in flight order.
        rate_hz: sample rate, Hz.
        start_time: show time at which the first piece starts, s.

    Returns:
        t (T,), s; pos, vel, acc (N, T, 3) in m, m/s, m/s², from ``start_time`` to the end of the
        shortest drone's trajectory.
    """
    drones = [_concatenate([read_csv(p) for p in ([paths] if isinstance(paths, (str, Path))
                                                  else paths)], start_time)
              for paths in csv_paths]
    end = min(d.end for d in drones)
    t = start_time + np.arange(int(np.floor((end - start_time) * rate_hz + 1e-6)) + 1) / rate_hz
    pos, vel, acc = (np.stack([piecewise.evaluate(d, t, k) for d in drones]) for k in range(3))
    return t, pos, vel, acc


def part_files(folder: Path) -> list[list[Path]]:
    """The part CSVs in ``folder`` grouped per drone (by index) and in flight order."""
    grouped: dict[int, dict[int, Path]] = {}
    for path in Path(folder).glob("cf*_part*.csv"):
        match = _PART_NAME.search(path.name)
        if match:
            grouped.setdefault(int(match[1]), {})[int(match[2])] = path
    return [[parts[k] for k in sorted(parts)] for _, parts in sorted(grouped.items())]


def evaluate_folder(folder: Path, rate_hz: float = 100.0):
    """:func:`evaluate` on a folder written by :func:`write` (its start time from manifest.json)."""
    manifest = json.loads((Path(folder) / "manifest.json").read_text())
    return evaluate(part_files(folder), rate_hz, manifest["start_time"])


def as_trajectories(folder: Path, original: Trajectories) -> Trajectories:
    """The written polynomials of ``folder`` as :class:`Trajectories` sampled at the original's
    dense rate (other fields kept from ``original``), ready for ``safety.certify``."""
    t, pos, vel, acc = evaluate_folder(folder, original.rate_hz)
    return dataclasses.replace(original, t=t, pos=pos, vel=vel, acc=acc)


def _crazyflies_yaml(ground: np.ndarray) -> str:
    """The robot list for Crazyswarm2's ``launch.py`` and both servers (fileversion 3)."""
    lines = ["# Crazyswarm2 robot list written by swarmgpt: set each uri to your drone's radio address.",
             "# initial_position: where the drone stands on the floor before take-off (its",
             "# trajectory's first point), m; the motion-capture tracking starts from it.",
             "fileversion: 3", "robots:"]
    for n, (x, y, z) in enumerate(ground):
        lines += [f"  {robot_name(n)}:", "    enabled: true",
                  f"    uri: radio://0/80/2M/E7E7E7E7{n % 256:02X}",
                  f"    initial_position: [{x:.4f}, {y:.4f}, {z:.4f}]", "    type: cf21"]
    lines += ["robot_types:", "  cf21:", "    motion_capture:",
              "      tracking: librigidbodytracker  # or vendor (your motion capture's own tracking)",
              "      marker: default_single_marker", "      dynamics: default",
              "    big_quad: false", "    battery:", "      voltage_warning: 3.8  # V",
              "      voltage_critical: 3.7  # V",
              "all:", "  firmware_logging:", "    enabled: true", "    default_topics:",
              "      pose:", "        frequency: 10  # Hz", "      status:",
              "        frequency: 1  # Hz",
              "  firmware_params:", "    commander:", "      enHighLevel: 1",
              "    stabilizer:", "      estimator: 2  # Kalman", "      controller: 2  # Mellinger",
              "  reference_frame: world", "  broadcasts:", "    num_repeats: 15",
              "    delay_between_repeats_ms: 1"]
    return "\n".join(lines) + "\n"


def _readme(export: CrazyswarmExport, show_s: float) -> str:
    one_upload = len(export.part_starts) == 1
    lines = [
        "# Crazyswarm2 export (swarmgpt)", "",
        "* `cfN_partK.csv`: drone N's trajectory (N counts from 0, as in swarmgpt), part K, in "
        "Crazyswarm's `uav_trajectory` CSV layout: degree-7 pieces, lowest power first, each in "
        "local time 0..duration; position, velocity, acceleration and jerk are continuous at "
        "every join and across parts. Every file has at least two pieces.",
        "* Every trajectory starts **on the ground** (its first point is the drone's "
        "`initial_position` in `crazyflies.yaml`), takes off, flies the show, lands and ends on "
        "the ground: take-off and landing are part of the certified trajectory.",
        f"* Show time is song time: the trajectories start at show time {export.start_time:g} s, "
        f"so **the song starts {-export.start_time:.2f} s after take-off begins** "
        f"(`fly_show.py` prints SONG then). The flight lasts {show_s:.2f} s.",
        "* Trajectories are **absolute** world coordinates: `startTrajectory(..., relative=False)` "
        "(Crazyswarm2 defaults to relative=True).",
        f"* The polynomials stay within {export.tol_m * 1000:.1f} mm of the certified trajectory "
        f"(largest distance, evaluated in float32 as the Crazyflie does: "
        f"{export.max_fit_error_m * 1000:.2f} mm). `swarmgpt export` re-certifies them "
        "(`certificate.json`).",
        ("* **One upload per drone** (at most 31 pieces, the Crazyflie's trajectory memory): "
         "nothing is uploaded in flight, so both server backends fly it (`backend:=cpp` or "
         "`backend:=cflib`)." if one_upload else
         f"* **{len(export.part_starts)} parts per drone**, starting at the same show times for "
         f"every drone ({', '.join(f'{s:g}' for s in export.part_starts)} s); each part has at "
         f"most {PART_PIECES} pieces and is uploaded into the free half of the memory while the "
         "previous one flies. **Use the C++ server (`backend:=cpp`)**: Crazyswarm2's cflib "
         "server writes every upload at byte 0 whatever the piece offset and would overwrite "
         "the part in flight."),
        "* `fly_show.py` uploads part 1, starts each part on all drones at once with one "
        "broadcast `startTrajectory`, and stops the motors when the trajectories end on the "
        "floor. Ctrl-C aborts to a vertical landing (a drone above another stops one vertical "
        "envelope above it and hovers for you to land by hand).",
        "* `crazyflies.yaml`: the robot list (set each `uri`); `show.json`: the data "
        "`fly_show.py` reads.", "",
        "| drone | pieces | parts |", "|---|---|---|"]
    lines += [f"| {robot_name(n)} | {export.pieces[n]} | "
              f"{', '.join(p.name for p in parts)} |" for n, parts in enumerate(export.parts)]
    return "\n".join(lines) + "\n"


def write(trajectories: Trajectories, config: SwarmConfig, out_dir: Path, tol: float = 0.005,
          single_upload_tol: float = 0.01) -> CrazyswarmExport:
    """Write the Crazyswarm2 folder ``out_dir`` (replaced as a whole, atomically).

    Args:
        trajectories: the certified show (dense ``t``/``pos``/``vel``/``acc``), starting and
            ending on the ground.
        config: the swarm (its size must match).
        out_dir: the folder to create or replace.
        tol: largest allowed distance between the polynomials and the dense samples, m.
        single_upload_tol: coarsest tolerance tried to fit every drone in one upload, m.

    Returns:
        the files written and the fit figures.

    Raises:
        ExportError: a swarm-size mismatch, a bad tolerance, or a show that starts or ends in
            the air.
    """
    if trajectories.n_drones != config.n_drones:
        raise ExportError(f"crazyswarm: trajectories have {trajectories.n_drones} drones, the "
                          f"config {config.n_drones}")
    if not tol > 0:
        raise ExportError(f"crazyswarm: tol must be positive, got {tol}")
    require_ground_to_ground(trajectories, config, "crazyswarm")
    t = np.asarray(trajectories.t, dtype=float)
    out_dir = Path(out_dir)
    drones, used_tol = fit_swarm(trajectories, tol, single_upload_tol)
    error = max(float(np.linalg.norm(piecewise.evaluate_float32(_concatenate(parts, t[0]), t)
                                     - trajectories.pos[n], axis=-1).max())
                for n, parts in enumerate(drones))
    part_starts = tuple(float(p.start[0]) for p in drones[0])
    show_s = float(t[-1] - t[0])
    with atomic_folder(out_dir) as staging:
        files = []
        for n, parts in enumerate(drones):
            names = [f"{robot_name(n)}_part{k + 1}.csv" for k in range(len(parts))]
            for name, part in zip(names, parts):
                (staging / name).write_text(csv_text(part))
            files.append(tuple(out_dir / name for name in names))
        export = CrazyswarmExport(
            out_dir, tuple(files), tuple(sum(p.n_pieces for p in parts) for parts in drones),
            part_starts, error, used_tol, float(t[0]),
            ("cpp", "cflib") if len(part_starts) == 1 else ("cpp",))
        (staging / "crazyflies.yaml").write_text(_crazyflies_yaml(trajectories.pos[:, 0]))
        shutil.copyfile(FLY_SHOW, staging / "fly_show.py")
        (staging / "show.json").write_text(json.dumps({
            "robots": {robot_name(n): [p.name for p in ps] for n, ps in enumerate(files)},
            "parts": [[round(s - t[0], 6), round(float(p.duration.sum()), 6)]
                      for s, p in zip(part_starts, drones[0])],
            "part_pieces": PART_PIECES, "song_start_s": song_start(trajectories),
            "duration_s": show_s, "ground_z": float(config.ground[:, 2].min()),
            "envelope_m": [float(v) for v in config.theta]}, indent=1) + "\n")
        (staging / "README.md").write_text(_readme(export, show_s))
        (staging / "manifest.json").write_text(json.dumps({
            "format": "swarmgpt.crazyswarm/2", "start_time": float(t[0]), "duration_s": show_s,
            "tol_m": used_tol, "max_fit_error_m": error, "relative": False,
            "backends": list(export.backends), "part_starts": list(part_starts),
            "parts": {robot_name(n): [p.name for p in ps] for n, ps in enumerate(files)}},
            indent=1) + "\n")
    return export

"""Validation of choreography files: every problem, each one line with its numbers.

``parse_choreography`` checks the structure (keys, types, beats, drones, parameters against the
registry), then plans the valid actions in order and checks what they ask of the drones (speed,
acceleration, arena, formations that cannot be built, drones left inside each other's envelope:
:mod:`swarmgpt.motion.separation`). It collects every problem before raising,
so a language model can fix them all in one go.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ChoreographyError
from swarmgpt.motion.path import path_limits
from swarmgpt.motion.registry import Primitive, json_repr, registry_for
from swarmgpt.motion.clearance import BEAT_CLEARANCE, close_pairs
from swarmgpt.motion.separation import separation_problems
from swarmgpt.motion.timeline import (ActionTimeline, PlannedAction, WaypointTimeline, action_drones,
                                      plan_actions, waypoint_knots)
from swarmgpt.motion.types import Action, Choreography, Waypoint
from swarmgpt.music.energy import beat_pace
from swarmgpt.music.types import MusicAnalysis

ACTION_KEYS = ("primitive", "drones", "start_beat", "end_beat", "params")
TOP_KEYS = ("modality", "actions", "waypoints", "reading", "lights")
#: Speeds and accelerations this much over the limit are rounding, not a violation.
LIMIT_SLACK = 1e-6
#: Samples per waypoint segment when measuring the interpolant's peak speed.
SEGMENT_SAMPLES = 48
#: At most this many drone pairs are named per waypoint row.
PAIRS_SHOWN = 3


def planned_actions(actions: list[tuple[int, Action]], analysis: MusicAnalysis, config: SwarmConfig
                    ) -> tuple[list[PlannedAction], list[tuple[int, str]]]:
    """:func:`~swarmgpt.motion.timeline.plan_actions` on the song's beats, each action's pace
    following its beats' loudness (:func:`swarmgpt.music.energy.beat_pace`): what validation,
    rendering and the separation check all fly."""
    return plan_actions(actions, analysis.beat_times, config, beat_pace(analysis.beat_dbfs))


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _point(p: np.ndarray) -> str:
    return str([round(float(v), 3) for v in p])


def _versus(value: float, limit: float) -> tuple[str, str]:
    """Format a value and its limit so that they never print equal."""
    digits = 2
    while f"{value:.{digits}f}" == f"{limit:.{digits}f}" and digits < 6:
        digits += 1
    return f"{value:.{digits}f}", f"{limit:.{digits}f}"


def _beats_text(action: Action) -> str:
    return f"between beats {action.start_beat} and {action.end_beat}"


def _parse_beat(action: dict, key: str, n_beats: int, label: str, problems: list[str]) -> int | None:
    value = action[key]
    if not _is_int(value):
        problems.append(f"{label}: {key}={json_repr(value)} must be a beat number (an integer)")
        return None
    if value < 0:
        problems.append(f"{label}: {key} {value} is before the first beat 0")
        return None
    if value > n_beats - 1:
        problems.append(f"{label}: {key} {value} is past the last beat {n_beats - 1}")
        return None
    return value


def _parse_drones(value: Any, primitive: Primitive | None, n_drones: int, label: str,
                  problems: list[str]) -> str | tuple[int, ...] | None:
    if value == "all":
        drones: str | tuple[int, ...] = "all"
        count = n_drones
    elif isinstance(value, list) and value and all(_is_int(d) for d in value):
        bad = [d for d in value if not 0 <= d < n_drones]
        if bad:
            problems.append(f"{label}: drone(s) {', '.join(map(str, bad))} do not exist (drones are 0..{n_drones - 1})")
            return None
        twice = sorted({d for d in value if value.count(d) > 1})
        if twice:
            problems.append(f"{label}: drone(s) {', '.join(map(str, twice))} listed more than once")
            return None
        drones, count = tuple(value), len(value)
    else:
        problems.append(f"{label}: drones={json_repr(value)} must be \"all\" or a non-empty list of drone numbers")
        return None
    if primitive is not None and primitive.drone_count is not None and count != primitive.drone_count:
        problems.append(f"{label}: {primitive.name} needs exactly {primitive.drone_count} drone(s), got {count}")
        return None
    return drones


def _parse_params(value: Any, primitive: Primitive, label: str, problems: list[str]) -> dict[str, Any] | None:
    if not isinstance(value, dict):
        problems.append(f"{label}: params must be an object, got {json_repr(value)}")
        return None
    names = [p.name for p in primitive.params]
    ok = True
    for key in value:
        if key not in names:
            close = difflib.get_close_matches(key, names, n=2)
            hint = f" (did you mean {', '.join(close)}?)" if close else (
                f" (it takes: {', '.join(names)})" if names else " (it takes none)")
            problems.append(f"{label}: unknown param {key}{hint}")
            ok = False
    out = {}
    for param in primitive.params:
        if param.name not in value:
            if param.required:
                problems.append(f"{label}: missing param {param.name} ({param.meaning})")
                ok = False
            else:
                out[param.name] = param.default
            continue
        checked, problem = param.check(value[param.name])
        if problem:
            problems.append(f"{label}: {problem}")
            ok = False
        out[param.name] = checked
    return out if ok else None


def _parse_action(index: int, item: Any, catalogue: dict[str, Primitive], analysis: MusicAnalysis,
                  config: SwarmConfig, problems: list[str]) -> Action | None:
    if not isinstance(item, dict):
        problems.append(f"action {index}: must be an object with keys {', '.join(ACTION_KEYS)}, got {json_repr(item)}")
        return None
    name = item.get("primitive")
    primitive = catalogue.get(name) if isinstance(name, str) else None
    label = f"action {index} ({name})" if primitive else f"action {index}"
    count = len(problems)
    if primitive is None:
        if "primitive" not in item:
            problems.append(f"{label}: missing key primitive")
        else:
            close = difflib.get_close_matches(str(name), list(catalogue), n=3, cutoff=0.5)
            hint = f" (closest: {', '.join(close)})" if close else f" (known: {', '.join(catalogue)})"
            problems.append(f"{label}: unknown primitive {json_repr(name)}{hint}")
    for key in item:
        if key not in ACTION_KEYS:
            problems.append(f"{label}: unknown key {key} (an action has {', '.join(ACTION_KEYS)})")
    for key in ("drones", "start_beat", "end_beat"):
        if key not in item:
            problems.append(f"{label}: missing key {key}")
    if len(problems) > count:
        return None
    drones = _parse_drones(item["drones"], primitive, config.n_drones, label, problems)
    start = _parse_beat(item, "start_beat", analysis.n_beats, label, problems)
    end = _parse_beat(item, "end_beat", analysis.n_beats, label, problems)
    if start is not None and end is not None and start >= end:
        problems.append(f"{label}: start_beat {start} must be before end_beat {end}")
    params = _parse_params(item.get("params", {}), primitive, label, problems)
    if len(problems) > count:
        return None
    return Action(primitive.name, drones, start, end, params)


def _without_overlaps(actions: list[tuple[int, Action]], n_drones: int, problems: list[str]
                      ) -> list[tuple[int, Action]]:
    """Drop (and report) every action that starts before an earlier one on the same drone ends."""
    busy_until = np.full(n_drones, -1)
    busy_with = np.full(n_drones, -1)
    kept = []
    for index, action in sorted(actions, key=lambda item: (item[1].start_beat, item[0])):
        drones = action_drones(action, n_drones)
        clash = drones[busy_until[drones] > action.start_beat]
        if clash.size:
            other = int(busy_with[clash[0]])
            problems.append(
                f"action {index} ({action.primitive}) overlaps action {other} "
                f"({dict(actions)[other].primitive}) on drone(s) {', '.join(map(str, clash.tolist()))}: "
                f"it starts at beat {action.start_beat}, before beat {int(busy_until[clash[0]])} where the other ends")
            continue
        busy_until[drones] = action.end_beat
        busy_with[drones] = index
        kept.append((index, action))
    return kept


def _worst(values: np.ndarray, over: np.ndarray) -> tuple[int, str]:
    """Index of the worst offender and a count note like ' (4 of 10 drones)'."""
    k = int(np.argmax(np.where(over, values, -np.inf)))
    count = int(over.sum())
    return k, f" ({count} of {over.size} drones)" if count > 1 else ""


def _limit_problems(item: PlannedAction, config: SwarmConfig) -> list[str]:
    """Speed, acceleration and arena problems of one planned action."""
    limits = path_limits(item.path)
    action, drones = item.action, item.drones
    label, when = f"action {item.index} ({action.primitive})", _beats_text(action)
    out = []
    v_max, a_max = config.limits.v_max, config.limits.a_max
    over = limits.peak_speed > v_max * (1 + LIMIT_SLACK)
    if over.any():
        k, note = _worst(limits.peak_speed, over)
        value, limit = _versus(limits.peak_speed[k], v_max)
        out.append(f"{label} drone {drones[k]} would fly {value} m/s {when}, limit {limit} m/s{note}")
    over = limits.peak_acceleration > a_max * (1 + LIMIT_SLACK)
    if over.any():
        k, note = _worst(limits.peak_acceleration, over)
        value, limit = _versus(limits.peak_acceleration[k], a_max)
        out.append(f"{label} drone {drones[k]} would accelerate at {value} m/s² {when}, limit {limit} m/s²{note}")
    lo, hi = config.flight_arena.lo, config.flight_arena.hi
    below, above = np.maximum(lo - limits.low, 0.0), np.maximum(limits.high - hi, 0.0)
    overshoot = np.maximum(below, above)  # (k, 3)
    outside = overshoot.max(axis=1) > 1e-9
    if outside.any():
        k, note = _worst(overshoot.max(axis=1), outside)
        axis = int(np.argmax(overshoot[k]))
        reached = limits.low[k, axis] if below[k, axis] >= above[k, axis] else limits.high[k, axis]
        name = "xyz"[axis]
        out.append(f"{label} drone {drones[k]} would reach {name} = {reached:.2f} m {when}, outside the arena "
                   f"{name} {lo[axis]:.2f}..{hi[axis]:.2f} m{note}")
    return out


def _parse_actions(data: Any, analysis: MusicAnalysis, config: SwarmConfig, problems: list[str]) -> tuple[Action, ...]:
    if not isinstance(data, list) or not data:
        problems.append("actions must be a non-empty list")
        return ()
    catalogue = registry_for(config)
    parsed = [(i, _parse_action(i, item, catalogue, analysis, config, problems)) for i, item in enumerate(data)]
    valid = [(i, a) for i, a in parsed if a is not None]
    planned, failures = planned_actions(_without_overlaps(valid, config.n_drones, problems), analysis, config)
    by_index = dict(valid)
    for index, message in failures:
        action = by_index[index]
        problems.append(f"action {index} ({action.primitive}) {_beats_text(action)}: {message}")
    for item in planned:
        problems.extend(_limit_problems(item, config))
    timeline = ActionTimeline(np.asarray(config.positions, dtype=float), tuple(planned))
    problems.extend(separation_problems(timeline, analysis.beat_times, show_end(analysis), config))
    return tuple(a for _, a in parsed if a is not None)


def _parse_waypoint(index: int, item: Any, analysis: MusicAnalysis, config: SwarmConfig,
                     problems: list[str]) -> Waypoint | None:
    if not isinstance(item, dict) or "beat" not in item or "positions" not in item:
        problems.append(f"waypoint {index}: must be an object with keys beat and positions")
        return None
    unknown = [k for k in item if k not in ("beat", "positions")]
    if unknown:
        problems.append(f"waypoint {index}: unknown key(s) {', '.join(unknown)}")
    count = len(problems)
    beat = _parse_beat(item, "beat", analysis.n_beats, f"waypoint {index}", problems)
    label = f"waypoint at beat {beat}" if beat is not None else f"waypoint {index}"
    rows = item["positions"]
    n = config.n_drones
    if not isinstance(rows, list):
        problems.append(f"{label}: positions must be a list of [x, y, z], one per drone")
        return None
    if len(rows) != n:
        problems.append(f"{label}: {len(rows)} rows for {n} drones")
    for r, row in enumerate(rows):
        if (not isinstance(row, list) or len(row) != 3 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in row)):
            problems.append(f"{label}: row {r} is {json_repr(row)}, need [x, y, z] (3 numbers)")
    if len(problems) > count:
        return None
    positions = np.asarray(rows, dtype=float)
    _check_row(positions, label, config, problems)
    return Waypoint(beat, positions)


def _check_row(positions: np.ndarray, label: str, config: SwarmConfig, problems: list[str]) -> None:
    """Arena and separation of one waypoint row (shape (n, 3), m)."""
    lo, hi = config.flight_arena.lo, config.flight_arena.hi
    outside = np.flatnonzero(np.any((positions < lo) | (positions > hi), axis=1))
    if outside.size:
        d = int(outside[0])
        more = f" ({outside.size} drones outside)" if outside.size > 1 else ""
        problems.append(f"{label}: drone {d} is sent to {_point(positions[d])}, outside the arena "
                        f"{list(config.flight_arena.min)}..{list(config.flight_arena.max)}{more}")
    if positions.shape[0] < 2:
        return
    pairs, scaled = close_pairs(positions, config.theta, BEAT_CLEARANCE)
    for (a, b), d in list(zip(pairs.tolist(), scaled.tolist()))[:PAIRS_SHOWN]:
        gap = float(np.linalg.norm(positions[a] - positions[b]))
        if gap < 1e-9:
            problems.append(f"{label}: drones {a} and {b} are both sent to {_point(positions[a])}")
        else:
            problems.append(f"{label}: drones {a} and {b} are {gap:.2f} m apart, too close at a beat "
                            f"(scaled distance {d:.2f} < {BEAT_CLEARANCE}; radii {list(config.radii)} m)")
    if len(pairs) > PAIRS_SHOWN:
        problems.append(f"{label}: {len(pairs)} pairs of drones are too close in all")


def waypoint_timeline(waypoints: tuple[Waypoint, ...], analysis: MusicAnalysis,
                      config: SwarmConfig) -> WaypointTimeline:
    """The interpolant through the start positions and ``waypoints`` (see ``waypoint_knots``)."""
    times, rows = waypoint_knots(config.positions, waypoints, analysis.beat_times, show_end(analysis))
    return WaypointTimeline.build(times, rows)


def show_end(analysis: MusicAnalysis) -> float:
    """The show's last instant: the song's end (and never before its last beat), s."""
    return max(float(analysis.duration), float(analysis.beat_times[-1]))


def _waypoint_speed_problems(waypoints: tuple[Waypoint, ...], analysis: MusicAnalysis,
                             config: SwarmConfig, problems: list[str]) -> None:
    first = waypoints[0]
    if analysis.beat_times[first.beat] <= 0.0:
        gap = np.linalg.norm(first.positions - config.positions, axis=1)
        if gap.max() > 1e-9:
            d = int(np.argmax(gap))
            problems.append(f"waypoint at beat {first.beat}: it is at t = 0 s, where drone {d} is still at its start "
                            f"{_point(config.positions[d])}, {gap[d]:.2f} m away")
            return
    timeline = waypoint_timeline(waypoints, analysis, config)
    beats = [w.beat for w in waypoints]
    times = [float(analysis.beat_times[b]) for b in beats]
    names = [f"beat {b}" for b in beats]
    if times[0] > 0.0:
        times, names = [0.0, *times], ["the start (t = 0 s)", *names]
    fraction = np.linspace(0.0, 1.0, SEGMENT_SAMPLES)
    starts, ends = np.array(times[:-1]), np.array(times[1:])
    samples = starts[:, None] + (ends - starts)[:, None] * fraction[None, :]  # (S, M)
    _, vel = timeline.evaluate(samples.ravel())
    speed = np.linalg.norm(vel, axis=-1).reshape(config.n_drones, len(starts), SEGMENT_SAMPLES).max(axis=2)
    v_max = config.limits.v_max
    for s in range(len(starts)):
        over = speed[:, s] > v_max * (1 + LIMIT_SLACK)
        if over.any():
            k, note = _worst(speed[:, s], over)
            value, limit = _versus(speed[k, s], v_max)
            problems.append(f"waypoints: drone {k} would fly {value} m/s between {names[s]} and {names[s + 1]}, "
                            f"limit {limit} m/s{note}")


def _parse_waypoints(data: Any, analysis: MusicAnalysis, config: SwarmConfig, problems: list[str]) -> tuple[Waypoint, ...]:
    if not isinstance(data, list) or not data:
        problems.append("waypoints must be a non-empty list of {beat, positions}")
        return ()
    count = len(problems)
    parsed = [_parse_waypoint(i, item, analysis, config, problems) for i, item in enumerate(data)]
    valid = [w for w in parsed if w is not None]
    for before, after in zip(valid, valid[1:]):
        if after.beat <= before.beat:
            problems.append(f"waypoint at beat {after.beat}: waypoint beats must increase, it follows beat {before.beat}")
    if len(problems) == count:
        _waypoint_speed_problems(tuple(valid), analysis, config, problems)
    return tuple(valid)


def parse_choreography(data: Any, analysis: MusicAnalysis, config: SwarmConfig,
                       source: str = "choreography") -> Choreography:
    """Validate a choreography (the parsed JSON) against the song and the swarm.

    Args:
        data: the choreography object (see :mod:`swarmgpt.motion.types`).
        analysis: the song's beats; beats in the file index ``analysis.beat_times``.
        config: the swarm: drone count, start positions, arena, envelope, limits.
        source: what to call the input in the error.

    Returns:
        the choreography, with every optional parameter filled in with its default.

    Raises:
        ChoreographyError: with one line per problem found, all of them.
    """
    if not isinstance(data, dict):
        raise ChoreographyError([f"expected a JSON object with \"actions\" or \"waypoints\", got {json_repr(data)[:80]}"], source)
    problems: list[str] = []
    for key in data:
        if key not in TOP_KEYS:
            problems.append(f"unknown key {key} (a choreography has {', '.join(TOP_KEYS)})")
    modality = data.get("modality", "primitives" if "actions" in data else "waypoints" if "waypoints" in data else None)
    reading = data.get("reading", "")
    if not isinstance(reading, str):
        problems.append(f"reading must be a string, got {json_repr(reading)[:80]}")
    light_settings = data.get("lights", {})
    if not isinstance(light_settings, dict):
        problems.append(f"lights must be an object of light settings, got {json_repr(light_settings)[:80]}")
    other = {"primitives": "waypoints", "waypoints": "actions"}.get(modality)
    if other in data:
        problems.append(f"{other} given with modality {json_repr(modality)}: use one modality")
    actions: tuple[Action, ...] = ()
    waypoints: tuple[Waypoint, ...] = ()
    if modality == "primitives":
        actions = _parse_actions(data.get("actions"), analysis, config, problems)
    elif modality == "waypoints":
        waypoints = _parse_waypoints(data.get("waypoints"), analysis, config, problems)
    else:
        problems.append(f"modality={json_repr(modality)} must be \"primitives\" (with actions) or \"waypoints\"")
    if problems:
        raise ChoreographyError(problems, source)
    return Choreography(modality, actions, waypoints, reading, dict(light_settings))


def load_choreography(path: str | FilePath, analysis: MusicAnalysis, config: SwarmConfig) -> Choreography:
    """Read and validate a choreography JSON file (see :func:`parse_choreography`)."""
    path = FilePath(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ChoreographyError(["no such file"], str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ChoreographyError([f"cannot read: {exc}"], str(path)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ChoreographyError([f"not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"], str(path)) from None
    return parse_choreography(data, analysis, config, source=str(path))


@dataclasses.dataclass(frozen=True, eq=False)
class ActionLimits:
    """What one action asks of its drones (see :func:`implied_limits`).

    Attributes:
        index: the action's position in the choreography.
        primitive, start_beat, end_beat: as in the action.
        drones: the drones it moves, shape (k,).
        peak_speed: shape (k,), m/s; compare with ``v_max``.
        peak_acceleration: shape (k,), m/s²; compare with ``a_max``.
        low, high: smallest and largest coordinates reached, shape (k, 3), m.
    """

    index: int
    primitive: str
    start_beat: int
    end_beat: int
    drones: np.ndarray
    peak_speed: np.ndarray
    peak_acceleration: np.ndarray
    low: np.ndarray
    high: np.ndarray
    v_max: float
    a_max: float


def implied_limits(choreography: Choreography, analysis: MusicAnalysis, config: SwarmConfig) -> list[ActionLimits]:
    """Per action and drone, the peak speed and acceleration (and extent) its parameters imply,
    each action starting where the previous ones left its drones. Actions that cannot be
    planned are left out (validation reports them).

    Returns:
        one entry per plannable action, in time order.
    """
    planned, _ = planned_actions(list(enumerate(choreography.actions)), analysis, config)
    out = []
    for item in planned:
        limits = path_limits(item.path)
        out.append(ActionLimits(item.index, item.action.primitive, item.action.start_beat, item.action.end_beat,
                                item.drones, limits.peak_speed, limits.peak_acceleration, limits.low, limits.high,
                                config.limits.v_max, config.limits.a_max))
    return out

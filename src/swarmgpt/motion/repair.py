"""What the motion stage can repair when the certificate finds a problem: more beats for an action.

The certificate says which drones, when, and by how much (late on a beat, too close, too fast).
Most such findings in a designed show come from an action that asks a crowd to cover too much
ground in too little time: a formation change across the room in four beats, a fast spiral
threading drones past each other. The motion stage owns the timing of every action, so it can
give such an action more beats, taken from the start of the actions that follow it on the same
drones, and the filter gets a slower, easier reference. Nothing else about the design changes,
and every repair is said in words with its reason ("the form_grid change ending at beat 48 got 4
more beats: drones 117 and 125 missed it by up to 1.44 m").

Findings are read by duck typing (``kind``, ``drones``, ``t_start``, ``t_end``, ``value``,
``limit``: a :class:`swarmgpt.safety.Violation` fits), so this stage needs nothing from the
safety stage but the data it hands over.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ChoreographyError
from swarmgpt.motion.registry import REGISTRY
from swarmgpt.motion.timeline import action_drones
from swarmgpt.motion.types import Action, Choreography
from swarmgpt.motion.validate import parse_choreography
from swarmgpt.music.types import MusicAnalysis

#: Actions lengthened per round at most: the earliest problems first, since every later second
#: of the flight depends on them.
MAX_ACTIONS_PER_ROUND = 3
#: A late drone catches up at about this share of the top speed.
CATCH_UP_SHARE = 0.5
#: An action that collided or broke a limit gets this share of its length added.
EASE_SHARE = 0.5
#: An action that gives up beats keeps at least this share of its length, and at least 2 beats.
KEEP_SHARE = 0.5


@dataclasses.dataclass(frozen=True, eq=False)
class Repair:
    """A repaired choreography and what was changed, one line per action, with the reason."""

    choreography: Choreography
    notes: tuple[str, ...]


def _time(analysis: MusicAnalysis, beat: int) -> float:
    return float(analysis.beat_times[beat])


def _culprit(finding: Any, actions: tuple[Action, ...], analysis: MusicAnalysis, n: int) -> int | None:
    """The action a finding belongs to: the one whose end beat a late drone missed, or the one
    its drones were flying when the problem started; None for take-off, landing or a hold."""
    drones = set(int(d) for d in finding.drones)
    for index, action in enumerate(actions):
        if not drones & set(action_drones(action, n).tolist()):
            continue
        start, end = _time(analysis, action.start_beat), _time(analysis, action.end_beat)
        if finding.kind == "waypoint":
            if abs(end - finding.t_start) < 1e-6:
                return index
        elif start - 1e-9 <= finding.t_start <= end + 1e-9:
            return index
    return None


def _reason(findings: list[Any]) -> str:
    """Why an action needs more time, in words and numbers."""
    drones = sorted({int(d) for f in findings for d in f.drones})
    who = f"drone {drones[0]}" if len(drones) == 1 else (
        f"drones {', '.join(map(str, drones[:4]))}" + (f" and {len(drones) - 4} more" if len(drones) > 4 else ""))
    kinds = {f.kind for f in findings}
    if kinds == {"waypoint"}:
        worst = max(f.value for f in findings)
        return f"{who} missed it by up to {worst:.2f} m"
    if "collision" in kinds:
        worst = min(f.value for f in findings if f.kind == "collision")
        return f"{who} came within scaled distance {worst:.2f} of each other (< 1)"
    limit = next(f for f in findings if f.kind != "waypoint")
    return f"{who} broke the {limit.kind} limit ({limit.value:.2f} > {limit.limit:.2f})"


def _needed_beats(action: Action, findings: list[Any], analysis: MusicAnalysis, config: SwarmConfig) -> int:
    """Beats to add so the drones can make it: the time a late drone needs to catch up, or a
    share of the action's length when they came too close or too fast."""
    length = _time(analysis, action.end_beat) - _time(analysis, action.start_beat)
    late = [f.value for f in findings if f.kind == "waypoint"]
    seconds = max(late, default=0.0) / (CATCH_UP_SHARE * config.limits.v_max)
    if any(f.kind != "waypoint" for f in findings):
        seconds = max(seconds, EASE_SHARE * length)
    interval = float(np.median(np.diff(analysis.beat_times)))
    return max(1, math.ceil(seconds / interval - 1e-9))


def _lengthen(actions: list[Action], index: int, extra: int, n_drones: int, last_beat: int) -> list[Action] | None:
    """``actions`` with action ``index`` ending ``extra`` beats later and every action of its
    drones that starts in between starting then; None when a following action would get too
    short or the song too long."""
    action = actions[index]
    new_end = action.end_beat + extra
    if new_end > last_beat:
        return None
    drones = set(action_drones(action, n_drones).tolist())
    out = list(actions)
    for k, other in enumerate(actions):
        if k == index or not drones & set(action_drones(other, n_drones).tolist()):
            continue
        if action.end_beat <= other.start_beat < new_end:
            keep = max(2, math.ceil(KEEP_SHARE * (other.end_beat - other.start_beat)))
            if other.end_beat - new_end < keep:
                return None
            out[k] = dataclasses.replace(other, start_beat=new_end)
    out[index] = dataclasses.replace(action, end_beat=new_end)
    return out


def _describe(action: Action, extra: int) -> str:
    kind = "change" if REGISTRY[action.primitive].kind == "formation" else "move"
    return (f"the {action.primitive} {kind} ending at beat {action.end_beat} got {extra} more "
            f"beat{'s' if extra != 1 else ''} (now beats {action.start_beat}-{action.end_beat + extra})")


def repair(choreography: Choreography, findings: Iterable[Any], analysis: MusicAnalysis,
           config: SwarmConfig) -> Repair | None:
    """Give the actions behind the certificate's findings more beats.

    Args:
        choreography: a validated primitives choreography.
        findings: the certificate's violations (``kind``, ``drones``, ``t_start``, ``value``,
            ``limit``), any order.
        analysis, config: the song and the swarm it was validated for.

    Returns:
        the repaired choreography (validated again) with one note per lengthened action, or
        None when nothing could be repaired (waypoint choreographies, problems during take-off
        or landing, no room left in the song).
    """
    if choreography.modality != "primitives":
        return None
    n = config.n_drones
    by_action: dict[int, list[Any]] = {}
    for finding in sorted(findings, key=lambda f: f.t_start):
        index = _culprit(finding, choreography.actions, analysis, n)
        if index is not None:
            by_action.setdefault(index, []).append(finding)
    actions = list(choreography.actions)
    notes = []
    for index, found in list(by_action.items())[:MAX_ACTIONS_PER_ROUND]:
        action = actions[index]
        extra = _needed_beats(action, found, analysis, config)
        while extra >= 1:
            candidate = _lengthen(actions, index, extra, n, analysis.n_beats - 1)
            if candidate is not None and _valid(choreography, candidate, analysis, config):
                notes.append(f"{_describe(action, extra)}: {_reason(found)}")
                actions = candidate
                break
            extra //= 2
    if not notes:
        return None
    return Repair(dataclasses.replace(choreography, actions=tuple(actions)), tuple(notes))


def _valid(choreography: Choreography, actions: list[Action], analysis: MusicAnalysis,
           config: SwarmConfig) -> bool:
    """Whether the choreography with ``actions`` still validates (limits, arena, formations)."""
    data = dataclasses.replace(choreography, actions=tuple(actions)).to_dict()
    try:
        parse_choreography(data, analysis, config)
    except ChoreographyError:
        return False
    return True

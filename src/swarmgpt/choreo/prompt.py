"""The texts the model reads: the task, the song, the swarm, the rules, the primitive catalogue
(generated from the registry, never written twice), a worked example and the answer format.

The system message is the same for every part of a song (a local model reuses its cached
prefix); each part's user message holds that part's music, the swarm's state and the request.
Numbers are SI (m, s) except waypoints, which the model reads and writes in integer centimetres
(:data:`swarmgpt.choreo.schema.CM_PER_M`).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from swarmgpt.choreo.parts import Part
from swarmgpt.choreo.schema import CM_PER_M
from swarmgpt.config import SwarmConfig
from swarmgpt.music.types import MusicAnalysis

AnswerKind = Literal["actions", "decision", "waypoints"]
#: Above this many drones the prompt summarises positions instead of listing them
#: (except for waypoints, where the model needs every drone).
LIST_POSITIONS_UP_TO = 20


def _number(value: float, digits: int = 2) -> str:
    text = f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _range_text(param: Any) -> str:
    if param.kind == "enum":
        return "one of " + ", ".join(map(str, param.choices))
    if param.kind == "bool":
        return "true or false"
    if param.kind == "points":
        return "a list of [x, y, z] in m, one per drone of the action"
    unit = f" {param.unit}" if param.unit else ""
    kind = "integer" if param.kind == "int" else "number"
    return f"{kind} {_number(param.minimum)} to {_number(param.maximum)}{unit}"


def catalogue(registry: Mapping[str, Any], names: Sequence[str] | None = None,
              detail: bool = True) -> str:
    """The primitive catalogue: one line per primitive (all, or ``names``); with ``detail``
    one more line per parameter (unit, range, default, meaning), else the meaning alone (a
    decision names a primitive; the designer sets its values)."""
    lines = []
    for name in names or list(registry):
        primitive = registry[name]
        count = f"; exactly {primitive.drone_count} drone(s)" if primitive.drone_count else ""
        head = f"- {primitive.name} ({primitive.kind}{count}): {primitive.meaning}"
        if not detail:
            lines.append(head)
            continue
        lines.append(head)
        for p in primitive.params:
            default = "required" if p.default is None else f"default {json.dumps(p.default)}"
            lines.append(f"    {p.name}: {_range_text(p)}, {default}; {p.meaning}")
    return "\n".join(lines)


def chord_reading(chords: Sequence[str]) -> str:
    """'mostly minor (A:min 6, C:maj 4, ...)' for a run of chord labels."""
    known = [c for c in chords if c != "N"]
    if not known:
        return "no clear chords"
    minor = sum(c.endswith(":min") for c in known)
    mood = "mostly minor" if minor * 2 > len(known) else "mostly major"
    top = ", ".join(f"{c} {n}" for c, n in Counter(known).most_common(3))
    return f"{mood} ({top})"


def song_overview(analysis: MusicAnalysis) -> str:
    """Tempo, length and the sections with their loudness."""
    lines = [f"Song: {_number(analysis.duration, 1)} s, {analysis.n_beats} beats, tempo "
             f"{_number(analysis.tempo_bpm, 1)} BPM, chords {chord_reading(analysis.beat_chords)}.",
             "Sections (beats, seconds, loudness):"]
    for s in analysis.sections:
        lines.append(f"  {s.label}{s.index}: beats {s.start_beat}-{s.end_beat}, "
                     f"{_number(s.start, 1)}-{_number(s.end, 1)} s, {_number(s.energy_dbfs, 1)} dBFS")
    return "\n".join(lines)


def beat_table(analysis: MusicAnalysis, beats: Sequence[int]) -> str:
    """One line per grid beat: index, time (s), interval to the next grid beat (s), novelty
    (0-1), loudness (dBFS), chord."""
    times = analysis.beat_times
    lines = ["beat,time_s,interval_s,novelty,dBFS,chord"]  # CSV: the fewest tokens per row
    for k, b in enumerate(beats):
        interval = times[beats[k + 1]] - times[b] if k + 1 < len(beats) else 0.0
        lines.append(f"{b},{_number(times[b])},{_number(interval)},"
                     f"{_number(analysis.beat_novelty[b])},{_number(analysis.beat_dbfs[b], 1)},"
                     f"{analysis.beat_chords[b]}")
    return "\n".join(lines)


def swarm_state(positions: np.ndarray, protocol: AnswerKind) -> str:
    """Where the drones are (positions shape (n, 3), m): a summary, plus every position for
    waypoint answers (in cm: they need them all) and for actions on a small swarm (in m); a
    decision moves the whole swarm and needs only the summary."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    centre = positions.mean(axis=0)
    lines = [f"{positions.shape[0]} drones, centre ({', '.join(_number(v) for v in centre)}) m, "
             f"spread x {_number(lo[0])}..{_number(hi[0])}, y {_number(lo[1])}..{_number(hi[1])}, "
             f"z {_number(lo[2])}..{_number(hi[2])} m."]
    if protocol == "waypoints":
        cm = np.rint(positions * CM_PER_M).astype(int)
        lines.append("Positions [x, y, z] in cm, drone 0 first: " + json.dumps(cm.tolist()))
    elif protocol == "actions" and positions.shape[0] <= LIST_POSITIONS_UP_TO:
        lines.append("Positions [x, y, z] in m, drone 0 first: "
                     + json.dumps(np.round(positions, 2).tolist()))
    return "\n".join(lines)


def rules(protocol: AnswerKind) -> str:
    """The rules every answer keeps; their numbers come with each part (:func:`limits`)."""
    lines = [
        "- Motions start and end only on the beats listed for the part.",
        "- Drones stay inside the room, never faster than the top speed, and keep their spacing; "
        "never send two drones to the same point.",
    ]
    if protocol == "actions":
        lines.append("- Every drone has exactly one action at every beat of the part; use a "
                     "'hold' kind of primitive to stay still. Drones are 'all' or a list of numbers.")
    if protocol == "decision":
        lines.append("- Pick one of the primitives allowed for the part; each is set to fly and to fit "
                     "what was asked.")
    if protocol == "waypoints":
        lines.append("- Give every drone's [x, y, z] in whole centimetres at every listed beat.")
    lines.append("- Match the music: calm, quiet parts slow and small; loud, novel parts big and fast.")
    return "\n".join(lines)


def limits(config: SwarmConfig, analysis: MusicAnalysis, every: int) -> str:
    """The room, the top speed as a distance per grid step, and the spacing."""
    interval = float(np.median(np.diff(analysis.beat_times))) if analysis.n_beats > 1 else 0.5
    step = config.limits.v_max * interval * every
    lo, hi = config.flight_arena.min, config.flight_arena.max
    return (f"Room: x {_number(lo[0])}..{_number(hi[0])}, y {_number(lo[1])}..{_number(hi[1])}, "
            f"z {_number(lo[2])}..{_number(hi[2])} m. Top speed {_number(config.limits.v_max)} m/s: "
            f"at most {_number(step)} m from one listed beat (every {every} beat(s)) to the next. "
            f"Spacing {_number(config.spacing)} m.")


TASK = ("You are the choreographer of a drone light show. Drones dance to a song. You design "
        "the motion one part of the song at a time and answer in JSON.")
READING = "First write a short reading: the mood, whether it sounds major or minor, and your plan. Then the motion."


def system_prompt(registry: Mapping[str, Any], protocol: AnswerKind, example: dict[str, Any],
                  names: Sequence[str] | None = None) -> str:
    """The message shared by every part of every song: task, rules, catalogue (all primitives
    or ``names``), worked example. It holds nothing song- or swarm-specific, so a local model
    evaluates it once per process and reuses its cache."""
    sections = [TASK if protocol == "decision" else f"{TASK} {READING}", "Rules:\n" + rules(protocol)]
    if protocol != "waypoints":
        # A decision names a primitive and the designer sets its values: ranges would only
        # cost tokens.
        heading = "name (kind): meaning" if protocol == "decision" else "name (kind): meaning; parameters"
        sections.append(f"Motion primitives ({heading}):\n"
                        + catalogue(registry, names, detail=protocol != "decision"))
    sections.append("Example answer:\n" + json.dumps(example))
    return "\n\n".join(sections)


def part_prompt(analysis: MusicAnalysis, config: SwarmConfig, part: Part, n_parts: int,
                positions: np.ndarray, request: str, protocol: AnswerKind, history: Sequence[str] = (),
                current: str | None = None, allowed: Sequence[str] | None = None,
                brief: str = "") -> str:
    """The user message of one part.

    Args:
        positions: the drones at the part's start, shape (n, 3), m.
        history: the user's earlier requests, oldest first (for refinements).
        current: the part's current design as JSON (for refinements).
        allowed: the primitives a decision may pick for this part.
        brief: what the brief asks of this part (:mod:`swarmgpt.choreo.brief`), in words.
    """
    times = analysis.beat_times
    every = part.grid[1] - part.grid[0] if len(part.grid) > 1 else 1
    if protocol == "decision":
        # Every allowed primitive already flies and fits the brief: the model needs the part's
        # music and the wishes, not the whole song (a shorter prompt is most of the speed of a
        # small local model: ~18 ms a prompt token on a shared core).
        return "\n".join(_decision_lines(analysis, part, n_parts, request, history, current, allowed, brief))
    lines = [song_overview(analysis), limits(config, analysis, every), "",
             f"Part {part.index + 1} of {n_parts}: section {part.label}{part.section}, beats "
             f"{part.start_beat} to {part.end_beat} ({_number(times[part.start_beat], 1)}-"
             f"{_number(times[part.end_beat], 1)} s), chords "
             f"{chord_reading(analysis.beat_chords[part.start_beat:part.end_beat + 1])}.",
             beat_table(analysis, _table_beats(analysis, part, protocol)), "",
             "The drones at beat " + str(part.start_beat) + ": "
             + swarm_state(positions, protocol)]
    if protocol == "waypoints":
        lines.append(f"Answer the positions at beats {', '.join(map(str, part.grid[1:]))}.")
    elif protocol == "actions":
        lines.append(f"Answer actions covering beats {part.start_beat} to {part.end_beat}.")
    lines += _wishes(request, history, current, allowed, brief)
    return "\n".join(lines)


def _decision_lines(analysis: MusicAnalysis, part: Part, n_parts: int, request: str,
                    history: Sequence[str], current: str | None, allowed: Sequence[str] | None,
                    brief: str) -> list[str]:
    """A decision's message: the part's music in one line, then the wishes. Where the drones
    are is left out (every allowed primitive is already set to fly from there), and numbers
    are rounded: a small model reads each digit as a token."""
    beats = slice(part.start_beat, part.end_beat + 1)
    power = np.power(10.0, analysis.beat_dbfs[beats] / 10.0).mean()
    lines = [f"Part {part.index + 1} of {n_parts}: section {part.label}, beats {part.start_beat}-{part.end_beat}, "
             f"tempo {analysis.tempo_bpm:.0f} BPM, loudness {10 * np.log10(max(power, 1e-12)):.0f} dBFS, "
             f"{chord_reading(analysis.beat_chords[beats]).split(' (')[0]}."]
    return lines + _wishes(request, history, current, allowed, brief)


def _wishes(request: str, history: Sequence[str], current: str | None, allowed: Sequence[str] | None,
            brief: str) -> list[str]:
    """The end of a part's message: what may be used, what the brief asks, and the words."""
    lines = []
    if allowed is not None:
        lines.append("Primitives allowed in this part: " + ", ".join(allowed) + ".")
    if brief:
        lines.append(f"This part must be: {brief}.")
    if history:
        lines.append("Earlier requests: " + " | ".join(history))
    if current is not None:
        lines.append("Current design of this part: " + current)
        lines.append(f"Change it as asked: {request}")
    else:
        lines.append(f"The audience asked for: {request}")
    return lines


def _table_beats(analysis: MusicAnalysis, part: Part, protocol: AnswerKind) -> Sequence[int]:
    """The part's grid beats; a decision spans the whole part, so bar lines are enough."""
    if protocol != "decision":
        return part.grid
    bars = [b for b in part.grid if (b - analysis.downbeat_phase) % analysis.beats_per_bar == 0]
    return sorted({part.start_beat, *bars, part.end_beat})


def correction_prompt(problems: Sequence[str], note: str = "") -> str:
    """The message that hands the problems of an answer back to the model."""
    lines = [f"Your answer has {len(problems)} problem(s):", *(f"- {p}" for p in problems)]
    if note:
        lines.append(note)
    lines.append("Answer again with the whole corrected JSON.")
    return "\n".join(lines)

"""Checking designs against their brief, with the numbers: per part (to choose options and to
correct an answer) and per target (the "asked → got" report).

Every check reads :mod:`swarmgpt.choreo.measures` on rendered motion; none reads what the model
says about its own answer.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from swarmgpt.choreo.brief import (CHANGE_WORDS, CIRCLING_FLOOR, LEVELS, MARGIN, MEASURE_OF, SPEED_FLOOR,
                                   THRESHOLDS, Brief, Goal, Target, speed_band, target_speed)
from swarmgpt.choreo.levels import Option
from swarmgpt.choreo.measures import Measures

#: Options offered to the model per part, and per primitive among them.
OFFERED = 5
PER_PRIMITIVE = 1
#: A first design's options keep within this factor of the part's target speed where at
#: least :data:`TRACK_CHOICES` do (else the closest that many): the speed band alone let the
#: model pick 1.4x the target in a mid part and 0.7x in the loud one, and the song's loud
#: parts came out no faster than its middling ones.
TRACK = 1.15
TRACK_CHOICES = 2
FORMATION_OR_HOLD = ("formation", "hold")
#: Primitives named for turning: asked for, they must visibly turn (this circling share).
TURNING = frozenset({"rotate", "spiral", "spiral_speed", "helix", "twister"})
VISIBLE_TURN = 0.3
#: An option whose end state fills more than this share of the room's width (or whose mean
#: height is above this share of its height) is ranked down: the parts after it would have no
#: room left to move.
ROOM_SHARE = 0.6


def _fmt(value: float, unit: str) -> str:
    return f"{value:.2f} {unit}".strip()


def required(measure: str, direction: int, before: float, margin: bool = False) -> float:
    """The value a change of ``measure`` in ``direction`` must reach from ``before``."""
    kind, up, down = THRESHOLDS[measure]
    extra = MARGIN.get(kind, 0.0) if margin else (1.0 if kind == "ratio" else 0.0)
    if kind == "delta":
        return before + (up + extra if direction > 0 else -(down + extra))
    if measure == "speed":
        base = max(before, SPEED_FLOOR)
        return base * up * extra if direction > 0 else before * down / extra
    if measure == "circling" and direction > 0:
        return min(max(before * up * extra, before + CIRCLING_FLOOR), 0.9)
    return before * up * extra if direction > 0 else before * down / extra


def change_met(measure: str, direction: int, before: float, after: float, margin: bool = False) -> bool:
    need = required(measure, direction, before, margin)
    if direction > 0:
        return after >= need - 1e-9
    return after <= need + 1e-9 or (measure == "circling" and after <= 0.05)


def change_problem(measure: str, direction: int, before: float, after: float, where: str) -> str:
    """The self-correction line of a missed change, with its numbers."""
    name = MEASURE_OF[measure]
    unit = {"mean_speed": "m/s", "mean_height": "m", "spread": "m", "amplitude": "m"}.get(name, "")
    need = required(measure, direction, before)
    word = CHANGE_WORDS[measure][0 if direction > 0 else 1]
    kind = THRESHOLDS[measure][0]
    by = (f"{'raise' if direction > 0 else 'lower'} it by >= {abs(need - before):.2f} {unit}".strip()
          if kind == "delta" else
          f"{'raise' if direction > 0 else 'lower'} it to {'>=' if direction > 0 else '<='} {_fmt(need, unit)}")
    return (f"asked {word} {where}: {name.replace('_', ' ')} {_fmt(before, unit)} -> {_fmt(after, unit)}; "
            f"choose values that {by}")


def goal_problems(goal: Goal, kind: str, primitive: str, measures: Measures, before: Measures | None,
                  v_max: float, want: tuple[str, ...] = (), where: str = "in this part",
                  margin: bool = False) -> list[str]:
    """What a part's design misses of its goal, one line each with the numbers.

    Args:
        kind: the primitive's kind (formation, motion, hold); ``want``: the primitives this
            piece of the part should use.
        before: the part's measures in the current version (refinements).
        margin: choosing options: demand the margin beyond the asked thresholds, and the
            music's default energy too (an answer is held only to what the words asked).
    """
    problems = []
    if primitive in goal.avoid:
        problems.append(f"{primitive} was asked not to appear {where}")
    if want and primitive not in want:
        problems.append(f"asked for {' or '.join(want)} {where}, got {primitive}")
    elif primitive in want and primitive in TURNING and measures.circling < VISIBLE_TURN:
        problems.append(f"asked for {primitive} {where}: it hardly turns (circling share "
                        f"{measures.circling:.2f}, needs >= {VISIBLE_TURN:.2f}); choose a faster turn")
    # The music's default energy steers the choice of options (formations included: a part
    # that should be lively is no time to stand in a star); only words are asked back, and a
    # formation's transit is not held to them.
    if before is None and not want_only_shape(want) and (
            margin or (goal.energy_words and kind not in FORMATION_OR_HOLD)):
        lo, hi = speed_band(goal.energy, v_max)
        if not lo <= measures.mean_speed <= hi:
            asked = level_name(goal.energy)
            source = f"'{goal.energy_words}'" if goal.energy_words else "the music"
            problems.append(f"asked {asked} ({source}) {where}: mean speed {measures.mean_speed:.2f} m/s, "
                            f"choose values that give {lo:.2f} to {hi:.2f} m/s")
    for measure, direction in goal.changes:
        if measure == "variety" or before is None:
            continue
        name = MEASURE_OF[measure]
        if not change_met(measure, direction, before[name], measures[name], margin):
            problems.append(change_problem(measure, direction, before[name], measures[name], where))
    return problems


def want_only_shape(want: tuple[str, ...]) -> bool:
    return bool(want) and all(p.startswith("form_") or p == "hold" for p in want)


def level_name(level: float) -> str:
    """The nearest named energy level."""
    return min(LEVELS, key=lambda name: abs(LEVELS[name] - level))


def _miss(goal: Goal, option: Option, before: Measures | None, v_max: float) -> float:
    """How far an option is from its goal, dimensionless (0 = on target): ranks options."""
    m = option.measures
    if before is None:
        target = target_speed(goal.energy, v_max)
        return abs(math.log((m.mean_speed + 0.02) / (target + 0.02)))
    miss = 0.0
    changed = dict(goal.changes)
    for measure, name in MEASURE_OF.items():
        b, a = before[name], m[name]
        if measure in changed:
            direction = changed[measure]
            aim = required(measure, direction, b, margin=True)
            miss += 0.0 if change_met(measure, direction, b, a, margin=True) else 1.0 + abs(a - aim) / (abs(aim) + 0.1)
            miss += 0.1 * abs(a - aim) / (abs(aim) + 0.1)  # just past the threshold, not far beyond
        else:
            miss += 0.2 * abs(a - b) / (abs(b) + 0.2)  # what was not asked stays as it was
    return miss


def choose(options: Sequence[Option], kinds: dict[str, str], goal: Goal, before: Measures | None,
           v_max: float, want: tuple[str, ...], recent: Sequence[str], old_end: np.ndarray | None = None,
           allowed: set[str] | None = None,
           room: tuple[np.ndarray, np.ndarray] | None = None,
           flies: Callable[[Option], bool] | None = None) -> tuple[list[Option], bool]:
    """The options to offer for one piece of a part, best first, and whether they all meet
    the goal (False: none does; the closest are offered and the report will say so).

    Args:
        kinds: primitive name -> kind; ``want``: primitives this piece should use;
        recent: primitives of the pieces just before (not repeated unless wanted);
        old_end: where the current version's part ends, shape (n, 3), m: among equally good
            options, those ending there keep the parts after it as they were.
        allowed: only these primitives (less variety), or None.
        room: the room's corners (lo, hi), each shape (3,), m: options that end filling its
            width or near its ceiling are ranked down (the parts after them need room).
        flies: the exact check an option must pass to be offered (the screen is coarse; this
            runs only on the few offered).
    """
    pool = [o for o in options if o.primitive not in goal.avoid]
    repeats: list[Option] = []
    if allowed:
        pool = [o for o in pool if o.primitive in allowed] or pool
    if want:
        wanted = [o for o in pool if o.primitive in want]
        pool = [o for o in wanted if o.primitive not in recent] or wanted or pool
    else:
        fresh = [o for o in pool if o.primitive not in recent]
        repeats, pool = pool, fresh or pool
    if not pool:
        pool = [o for o in options if kinds[o.primitive] == "hold"] or list(options)

    def fits(o: Option) -> bool:
        return not goal_problems(goal, kinds[o.primitive], o.primitive, o.measures, before, v_max,
                                 want, margin=True)

    def rank(o: Option) -> float:
        end = 0.0 if old_end is None else float(np.abs(o.end - old_end).max())
        crowded = 0.0
        if room is not None:
            size = room[1] - room[0]
            crowded = float(np.max(np.maximum(np.ptp(o.end, axis=0)[:2] / size[:2] - ROOM_SHARE, 0.0)))
            crowded += max(float((o.end[:, 2].mean() - room[0][2]) / size[2]) - ROOM_SHARE, 0.0)
        return _miss(goal, o, before, v_max) + 0.05 * end + 2.0 * crowded

    good = [o for o in pool if fits(o)]
    if not good and not want:
        # Variety gives way to the goal: after a formation that leaves little room to move,
        # the loud part after it repeated a recent motion rather than stand in a shape at
        # less than half its target speed.
        good = [o for o in repeats if fits(o)]
    if before is None:
        by_speed = sorted(good, key=lambda o: _miss(goal, o, None, v_max))
        close = [o for o in by_speed if _miss(goal, o, None, v_max) <= math.log(TRACK)]
        if len({o.primitive for o in close}) < TRACK_CHOICES:
            nearest: list[Option] = []  # the closest option of each primitive, closest first
            for option in by_speed:
                if all(n.primitive != option.primitive for n in nearest):
                    nearest.append(option)
            close = nearest[:TRACK_CHOICES] + [o for o in close if o not in nearest[:TRACK_CHOICES]]
        good = close
    ranked = sorted(good or pool, key=rank)
    # Nothing meets the goal: offer only the closest, so the model cannot pick a step back.
    keep = OFFERED if good else 1
    offered, per = [], Counter()
    for option in ranked:
        if per[option.primitive] < PER_PRIMITIVE and (flies is None or flies(option)):
            offered.append(option)
            per[option.primitive] += 1
        if len(offered) == keep:
            break
    return offered, bool(good)


# --- the report ---------------------------------------------------------------------------

def _beats(spans: Sequence[tuple[int, int]], parts: Sequence[int]) -> str:
    return ", ".join(f"{spans[k][0]}-{spans[k][1]}" for k in parts)


def _scope_text(target: Target, brief: Brief) -> str:
    words = target.scope_words
    where = f"beats {_beats(brief.spans, target.parts)}"
    if len(target.parts) == len(brief.spans):
        return f"everything ({where})"
    return f"{words} ({where})" if words else where


def _weighted(values: Sequence[Measures], weights: Sequence[float], name: str) -> float:
    w = np.asarray(weights, dtype=float)
    return float(np.dot([m[name] for m in values], w) / max(w.sum(), 1e-9))


def target_lines(brief: Brief, spans_seconds: np.ndarray, after: Sequence[Measures],
                 primitives_after: Sequence[list[str]], before: Sequence[Measures] | None,
                 primitives_before: Sequence[list[str]] | None, v_max: float) -> list[dict[str, Any]]:
    """One dict per target of the brief: name, scope, asked, got, ok and the numbers."""
    lines = []
    for target in brief.targets:
        parts = list(target.parts)
        weights = [spans_seconds[k] for k in parts]
        scope = _scope_text(target, brief)
        used = sorted({p for k in parts for p in primitives_after[k]})
        line: dict[str, Any] = {"name": target.name, "scope": scope, "parts": parts}
        if target.name == "energy":
            lo, hi = speed_band(target.level, v_max)
            got = _weighted([after[k] for k in parts], weights, "mean_speed")
            line |= {"asked": f"{level_name(target.level)} ('{target.words}'): mean speed {lo:.2f}-{hi:.2f} m/s",
                     "got": f"{got:.2f} m/s", "ok": bool(lo * 0.9 <= got <= hi * 1.1) or _shape_only(parts, brief),
                     "level": target.level, "low": lo, "high": hi, "value": got}
        elif target.name in ("motion", "avoid"):
            hits = [k for k in parts if set(primitives_after[k]) & set(target.primitives)]
            shown = " or ".join(target.primitives)
            if target.name == "motion":
                line |= {"asked": f"{shown} ('{target.words}')",
                         "got": (f"{shown} at beats {_beats(brief.spans, hits)}" if hits else
                                 f"not there; used {', '.join(used) or 'nothing'}"),
                         "ok": bool(hits), "parts_with": hits}
            else:
                line |= {"asked": f"no {shown} ('{target.words}')",
                         "got": (f"{shown} still at beats {_beats(brief.spans, hits)}" if hits else
                                 f"none; used {', '.join(used) or 'nothing'}"),
                         "ok": not hits, "parts_with": hits}
        elif target.name == "limit":
            unit = "m/s" if target.measure == "speed" else "m"
            peak = max(after[k].peak_speed for k in parts) if target.measure == "speed" else \
                max(after[k].mean_height for k in parts)
            line |= {"asked": f"'{target.words}'",
                     "got": (f"limit {target.value:.2f} {unit}; flown at most {peak:.2f} {unit}"
                             if target.measure == "speed" else f"mean height {peak:.2f} m"),
                     "ok": bool(peak <= target.value + 1e-6), "value": peak}
        elif target.measure == "variety":
            b = len({p for k in parts for p in (primitives_before or [[]] * len(after))[k]}) if primitives_before else 0
            a = len(set(used))
            ok = a >= b + 1 if target.direction > 0 else (a <= max(b - 1, 1))
            line |= {"asked": f"{CHANGE_WORDS['variety'][0 if target.direction > 0 else 1]} ('{target.words}'): "
                              f"{'>=' if target.direction > 0 else '<='} "
                              f"{b + 1 if target.direction > 0 else max(b - 1, 1)} different primitives",
                     "got": f"{b} -> {a} different primitives ({', '.join(used)})", "ok": bool(ok),
                     "before": b, "after": a}
        elif before is not None:
            name = MEASURE_OF[target.measure]
            b = _weighted([before[k] for k in parts], weights, name)
            a = _weighted([after[k] for k in parts], weights, name)
            need = required(target.measure, target.direction, b)
            unit = {"mean_speed": "m/s", "mean_height": "m", "spread": "m", "amplitude": "m"}.get(name, "")
            word = CHANGE_WORDS[target.measure][0 if target.direction > 0 else 1]
            rule = _rule(target.measure, target.direction)
            change = (f"{a - b:+.2f} {unit}".strip() if THRESHOLDS[target.measure][0] == "delta"
                      else f"{(a / b - 1) * 100:+.0f} %" if b > 1e-9 else "from 0")
            line |= {"asked": f"{word} ('{target.words}'): {name.replace('_', ' ')} {rule}",
                     "got": f"{_fmt(b, unit)} -> {_fmt(a, unit)} ({change})",
                     "ok": change_met(target.measure, target.direction, b, a), "before": b, "after": a,
                     "required": need}
        lines.append(line)
    return lines


def _shape_only(parts: Sequence[int], brief: Brief) -> bool:
    return all(want_only_shape(tuple(p for g in brief.goals[k].want for p in g)) for k in parts) and \
        all(brief.goals[k].want for k in parts)


def _rule(measure: str, direction: int) -> str:
    kind, up, down = THRESHOLDS[measure]
    if kind == "delta":
        return f"{'+' if direction > 0 else '-'}{up if direction > 0 else down:.1f} m or more"
    factor = up if direction > 0 else down
    if measure == "circling" and direction < 0:
        return f"<= {factor:.1f}x"
    return f"{'>=' if direction > 0 else '<='} {factor:.2f}x ({(factor - 1) * 100:+.0f} %)"


def describe(brief: Brief, analysis: Any, labels: Sequence[str]) -> str:
    """What the project reads in the words and the music, in one paragraph (never the words
    parroted back)."""
    from swarmgpt.music.energy import span_dbfs

    loud = span_dbfs(analysis, brief.spans)
    k_loud, k_quiet = int(np.argmax(loud)), int(np.argmin(loud))
    music = (f"Music: {analysis.duration:.0f} s at {analysis.tempo_bpm:.0f} BPM, {len(brief.spans)} parts; "
             f"loudest beats {brief.spans[k_loud][0]}-{brief.spans[k_loud][1]} ({loud[k_loud]:.1f} dBFS, "
             f"section {labels[k_loud]}), quietest beats {brief.spans[k_quiet][0]}-{brief.spans[k_quiet][1]} "
             f"({loud[k_quiet]:.1f} dBFS); music energy per part "
             + " ".join(f"{e:.2f}" for e in brief.music_energy) + ".")
    if not brief.targets:
        words = ("Nothing to change read in the words." if brief.refining else
                 "No wishes read in the words: the music sets the energy of every part.")
    else:
        pieces = []
        for t in brief.targets:
            where = _scope_text(t, brief)
            if t.name == "energy":
                pieces.append(f"{level_name(t.level)} in {where}")
            elif t.name == "motion":
                pieces.append(f"{' or '.join(t.primitives)} in {where}")
            elif t.name == "avoid":
                pieces.append(f"no {' or '.join(t.primitives)} in {where}")
            elif t.name == "limit":
                pieces.append(f"{t.measure} {t.value:.2f} at most in {where}")
            else:
                pieces.append(f"{CHANGE_WORDS[t.measure][0 if t.direction > 0 else 1]} in {where}")
        words = "Read from the words: " + "; ".join(pieces) + "."
        if not brief.refining:
            words += " Elsewhere the music sets the energy."
    return " ".join([music, words, *brief.notes])

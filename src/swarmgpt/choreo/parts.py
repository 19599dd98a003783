"""Splitting a song into parts the model designs one at a time.

A long song does not fit one prompt of a small model, and one giant answer is where models make
most mistakes. The design therefore goes part by part: the song's sections, long sections cut at
bar lines into pieces of at most ``max_beats`` beats. Each part is one small request that sees the
previous part's end state; the parts' actions join end to start, so the merged choreography has
contiguous beats and no overlaps.

Motions start and end on a coarse beat grid (every ``every``-th beat) that drones can follow.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from swarmgpt.music.types import MusicAnalysis

#: The grid is coarsened until its beats are at least this far apart, s.
MIN_GRID_INTERVAL = 0.75
GRID_STEPS = (1, 2, 4, 8)
MAX_PART_BEATS = 32


@dataclasses.dataclass(frozen=True)
class Part:
    """One request's worth of the song: beats ``start_beat .. end_beat`` (actions of this part
    start at ``start_beat`` and the last one ends at ``end_beat``).

    ``grid`` holds the beats motions may start/end on, from ``start_beat`` to ``end_beat``.
    """

    index: int
    section: int
    label: str
    start_beat: int
    end_beat: int
    grid: tuple[int, ...]


def grid_step(beat_times: np.ndarray, min_interval: float = MIN_GRID_INTERVAL) -> int:
    """The smallest step in :data:`GRID_STEPS` whose median beat distance is ≥ ``min_interval``.

    Args:
        beat_times: shape (B,), s.
    """
    interval = float(np.median(np.diff(beat_times))) if beat_times.shape[0] > 1 else min_interval
    for step in GRID_STEPS:
        if step * interval >= min_interval:
            return step
    return GRID_STEPS[-1]


def plan_parts(analysis: MusicAnalysis, every: int | None = None,
               max_beats: int = MAX_PART_BEATS) -> tuple[Part, ...]:
    """The parts of the song, in order, covering beat 0 to the last beat.

    Args:
        every: the grid step in beats; default :func:`grid_step`.
        max_beats: longest part, beats; longer sections are cut into near-equal pieces on the
            grid.
    """
    last = analysis.n_beats - 1
    if last < 1:
        return ()
    every = every or grid_step(analysis.beat_times)
    # Section starts snapped to the grid, so parts join on grid beats.
    starts = sorted({0, *(int(round(s.start_beat / every)) * every for s in analysis.sections)})
    # A tail shorter than one grid step joins the part before it.
    starts = [b for b in starts if b == 0 or last - b >= every]
    parts: list[Part] = []
    for number, start in enumerate(starts):
        end = starts[number + 1] if number + 1 < len(starts) else last
        section = _section_at(analysis, start)
        pieces = max(1, int(np.ceil((end - start) / max_beats)))
        cuts = [start + int(round((end - start) * k / pieces / every)) * every for k in range(pieces)] + [end]
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b <= a:
                continue
            grid = tuple(range(a, b, every)) + (b,)
            parts.append(Part(len(parts), section.index, section.label, a, b, grid))
    return tuple(parts)


def _section_at(analysis: MusicAnalysis, beat: int):
    for section in analysis.sections:
        if section.start_beat <= beat < section.end_beat:
            return section
    return analysis.sections[-1]


def analysis_until(analysis: MusicAnalysis, last_beat: int) -> MusicAnalysis:
    """The analysis cut after ``last_beat``: what a choreography of the parts so far must cover."""
    keep = last_beat + 1
    sections = tuple(dataclasses.replace(s, end_beat=min(s.end_beat, keep),
                                         end=min(s.end, float(analysis.beat_times[last_beat])))
                     for s in analysis.sections if s.start_beat < keep)
    return dataclasses.replace(
        analysis, duration=float(analysis.beat_times[last_beat]),
        beat_times=analysis.beat_times[:keep], beat_novelty=analysis.beat_novelty[:keep],
        beat_dbfs=analysis.beat_dbfs[:keep], beat_chords=analysis.beat_chords[:keep],
        sections=sections)


def split_part(part: Part, pieces: int) -> tuple[Part, ...]:
    """``part`` cut into up to ``pieces`` near-equal runs of its grid (each at least one grid
    step), in order; the pieces keep the part's index, section and label."""
    steps = len(part.grid) - 1
    pieces = max(1, min(pieces, steps))
    cuts = [part.grid[int(round(steps * k / pieces))] for k in range(pieces + 1)]
    return tuple(dataclasses.replace(part, start_beat=a, end_beat=b,
                                     grid=tuple(g for g in part.grid if a <= g <= b))
                 for a, b in zip(cuts[:-1], cuts[1:]) if b > a)


def parts_of_actions(analysis: MusicAnalysis, actions, every: int | None = None) -> tuple[Part, ...] | None:
    """The parts of a design made one action per part for the whole swarm (the decision
    protocol): one part per action, so a refinement can keep a part's action as it is. None
    when the design is not like that (actions on some drones, overlaps, gaps)."""
    every = every or grid_step(analysis.beat_times)
    ordered = sorted(actions, key=lambda a: a.start_beat)
    if not ordered or any(a.drones != "all" for a in ordered) or ordered[0].start_beat != 0:
        return None
    if any(b.start_beat != a.end_beat for a, b in zip(ordered, ordered[1:])):
        return None
    parts = []
    for k, action in enumerate(ordered):
        section = _section_at(analysis, action.start_beat)
        grid = tuple(sorted({*range(action.start_beat, action.end_beat, every), action.end_beat}))
        parts.append(Part(k, section.index, section.label, action.start_beat, action.end_beat, grid))
    return tuple(parts)

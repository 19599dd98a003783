"""What the filter can say beside the certificate: what it changed, and why a certificate failed.

The certificate (:mod:`swarmgpt.safety.certify`) judges trajectories without knowing how they
were made. This module reads the filter's own record: how far it moved drones off their paths to
spread a crowded crossing (``Trajectories.spread_m``), and, when the certificate finds drones
inside each other's envelope, the likeliest cause a user can fix: more drones near one of them
than the filter constrains (``[filter] max_neighbours``).
"""

from __future__ import annotations

import math

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.safety.types import SafetyReport, Trajectories

#: Hints listed at most.
MAX_HINTS = 5
#: Offsets below this are not worth telling, m.
SPREAD_NOTE_M = 0.05


def filter_notes(trajectories: Trajectories, report: SafetyReport, config: SwarmConfig) -> list[str]:
    """What the filter changed (:func:`spread_note`), then :func:`crowding_hints`."""
    note = spread_note(trajectories)
    return ([note] if note else []) + crowding_hints(trajectories, report, config)


def spread_note(trajectories: Trajectories) -> str | None:
    """One line on the crowded crossings the filter spread out, or None where it moved no drone
    by ``SPREAD_NOTE_M`` (or the trajectories were saved without the record)."""
    if trajectories.spread_m is None:
        return None
    offset = np.asarray(trajectories.spread_m, dtype=float)
    moved = int(np.sum(offset >= SPREAD_NOTE_M))
    if not moved:
        return None
    return (f"spread: the design brought drones within each other's envelope between beats; the filter "
            f"moved {moved} of {offset.size} drones up to {offset.max():.2f} m off their paths there "
            f"to keep them apart (the beats are unchanged; [filter] spread_crossings = false turns this off)")


def crowding_hints(trajectories: Trajectories, report: SafetyReport, config: SwarmConfig) -> list[str]:
    """One line per listed collision whose drones were crowded in the horizon before it (at most
    ``MAX_HINTS``; none for trajectories saved without the record)."""
    if trajectories.crowded is None:
        return []
    crowded = np.asarray(trajectories.crowded, dtype=bool)
    rate = float(trajectories.control_rate_hz)
    lookahead = config.filter.horizon / float(config.filter.rate_hz)
    limit = config.filter.max_neighbours
    hints = []
    for violation in report.violations:
        if violation.kind != "collision":
            continue
        first = max(0, math.floor((violation.t_start - lookahead) * rate))
        last = min(crowded.shape[0], math.ceil(violation.t_end * rate) + 1)
        busy = [d for d in violation.drones if crowded[first:last, d].any()]
        if busy:
            hints.append(
                f"drones {violation.drones[0]} and {violation.drones[1]} at {violation.t_start:.2f} s: more than "
                f"{limit} drones came near drone {busy[0]} in the {lookahead:.2f} s before, and the filter "
                f"avoids only the nearest {limit}; raise [filter] max_neighbours or spread the formation")
        if len(hints) == MAX_HINTS:
            break
    return hints

"""What the filter can say about a failed certificate: where its neighbour limit was the cause.

The certificate (:mod:`swarmgpt.safety.certify`) judges trajectories without knowing how they
were made. When it finds drones inside each other's envelope, this module looks at the filter's
own record (``Trajectories.crowded``) for the likeliest cause a user can fix: more drones near
one of them than the filter constrains (``[filter] max_neighbours``).
"""

from __future__ import annotations

import math

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.safety.types import SafetyReport, Trajectories

#: Hints listed at most.
MAX_HINTS = 5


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

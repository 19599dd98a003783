"""What a flight export needs of a show: it starts and ends with every drone on the ground.

A show is flown from the floor and back to it (take-off before beat 0 at t < 0, landing after
the song), and both are part of the certified trajectory. Crazyswarm2 and Skybrush fly exactly
what the files hold, so a show made before take-off and landing were part of it (starting and
ending in the air, ``phases`` None) would be started or stopped in mid-air; its flight files are
refused with the reason and the remedy.
"""

from __future__ import annotations

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ExportError
from swarmgpt.safety.types import Trajectories

#: Highest a drone may stand above the arena's floor and count as on the ground, m: ground
#: spots are a few cm above it, the choreography keeps 0.1 m above it.
GROUND_BAND_M = 0.1


def require_ground_to_ground(trajectories: Trajectories, config: SwarmConfig, what: str) -> None:
    """Raise :class:`ExportError` unless every drone's first and last samples are on the
    ground (within :data:`GROUND_BAND_M` of ``config.arena``'s floor).

    Args:
        trajectories: the certified show, ``pos`` shape (N, T, 3), m.
        config: the swarm; its arena's min z is the floor.
        what: the export's name, for the message.
    """
    floor = float(config.arena.min[2])
    for label, z in (("starts", trajectories.pos[:, 0, 2]), ("ends", trajectories.pos[:, -1, 2])):
        high = np.flatnonzero(z > floor + GROUND_BAND_M)
        if high.size:
            i = int(high[np.argmax(z[high])])
            raise ExportError(
                f"{what}: the show {label} in the air (drone {i} at z = {z[i]:.2f} m, "
                f"{high.size} of {z.size} drones above {floor + GROUND_BAND_M:.2f} m; the floor "
                f"is at {floor:.2f} m), so the drones would take off or stop their motors there. "
                "It was made before take-off and landing were part of a show: make it again "
                "(swarmgpt create, or refine it) to get a certified take-off and landing, then "
                "export it for flight. The video and light exports still work.")


def song_start(trajectories: Trajectories) -> float:
    """Seconds from the first sample (take-off begins) to the song's start at show time 0."""
    return -float(trajectories.t[0])


def flight_phases(trajectories: Trajectories) -> np.ndarray | None:
    """The show's [liftoff, airborne, landing, touchdown] times, shape (4,), s; None for a show
    made before they were recorded (``Trajectories.phases`` comes with ground-to-ground shows,
    so trajectories built without the field read as None too)."""
    phases = getattr(trajectories, "phases", None)
    return None if phases is None else np.asarray(phases, dtype=float)

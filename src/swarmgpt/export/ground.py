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

#: Farthest a drone's first sample may be from its ground spot (``config.ground``), and its last
#: above the highest ground spot, m.
GROUND_TOLERANCE_M = 0.05


def require_ground_to_ground(trajectories: Trajectories, config: SwarmConfig, what: str) -> None:
    """Raise :class:`ExportError` unless the show has its flight phases, every drone's first
    sample is at its ground spot and its last one on the ground (no higher than the highest
    ground spot), within :data:`GROUND_TOLERANCE_M`.

    Args:
        trajectories: the certified show, ``pos`` shape (N, T, 3), m.
        config: the swarm and its ground spots.
        what: the export's name, for the message.
    """
    ground = config.ground
    start_z, end_z = trajectories.pos[:, 0, 2], trajectories.pos[:, -1, 2]
    off = np.linalg.norm(trajectories.pos[:, 0] - ground, axis=-1) > GROUND_TOLERANCE_M
    for label, away, z in (("starts", off, start_z),
                           ("ends", end_z > ground[:, 2].max() + GROUND_TOLERANCE_M, end_z)):
        if away.any() or trajectories.phases is None:
            i = int(np.argmax(np.where(away, z, -np.inf))) if away.any() else int(np.argmax(z))
            raise ExportError(
                f"{what}: the show {label} in the air (drone {i} at z = {z[i]:.2f} m; "
                f"{int(away.sum())} of {z.size} drones away from the ground spots, flight phases "
                f"{'missing' if trajectories.phases is None else 'recorded'}), so the drones would "
                "take off or stop their motors there. It was made before take-off and landing "
                "were part of a show: make it again (swarmgpt create, or refine it) to get a "
                "certified take-off and landing, then export it for flight. The video and light "
                "exports still work.")


def song_start(trajectories: Trajectories) -> float:
    """Seconds from the first sample (take-off begins) to the song's start at show time 0."""
    return -float(trajectories.t[0])

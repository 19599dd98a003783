"""swarmgpt.motion: the primitive registry, choreography validation, and rendering to references.

Public API::

    REGISTRY, Param, Primitive                       # the catalogue (swarmgpt.motion.registry)
    PrimitiveFailure                                 # a primitive that cannot fly from here
    registry_for(config)                             # the catalogue with ranges narrowed to the arena
    parse_choreography(data, analysis, config)       # -> Choreography, or ChoreographyError
    load_choreography(path, analysis, config)
    implied_limits(choreography, analysis, config)   # -> [ActionLimits] peak speed/acc per drone
    render(choreography, analysis, config, rate_hz=None)  # -> Reference (the song, in the air)
    ground_to_ground(reference, config)              # -> Reference from liftoff to touchdown
    repair(choreography, findings, analysis, config)  # -> Repair (more beats where it failed) | None
    leaves_room(points, theta)                       # every pair keeps the clearance an action's end needs
"""

from swarmgpt.motion.flight import ground_to_ground
from swarmgpt.motion.path import PrimitiveFailure
from swarmgpt.motion.registry import REGISTRY, Param, Primitive, registry_for
from swarmgpt.motion.render import render
from swarmgpt.motion.repair import Repair, repair
from swarmgpt.motion.clearance import leaves_room
from swarmgpt.motion.validate import ActionLimits, implied_limits, load_choreography, parse_choreography

__all__ = ["REGISTRY", "Param", "Primitive", "PrimitiveFailure", "ActionLimits", "ground_to_ground", "implied_limits",
           "leaves_room", "load_choreography", "parse_choreography", "registry_for", "render", "Repair", "repair"]

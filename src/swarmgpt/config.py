"""Swarm configuration: drones, room, envelope and limits, with Crazyflie 2.1 defaults.

All quantities are SI (m, s, m/s, m/s²). The world frame is right-handed with z up. Drones are
indexed from 0 in the order of ``positions``.

A config is read from TOML::

    [swarm]
    positions = [[0.0, 0.0, 1.0], [0.6, 0.0, 1.0]]   # or: drones = 10 (a grid layout)
    spacing = 0.6                                    # layout spacing when `drones` is given
    ground = [[0.0, 0.0, 0.02], [0.6, 0.0, 0.02]]    # before take-off; default below positions
    [arena]
    min = [-3.0, -3.0, 0.0]                          # z: the floor; omit: it grows with the swarm
    max = [3.0, 3.0, 2.5]
    [envelope]
    radii = [0.125, 0.125, 0.3]                      # per-drone semi-axes: 0.25 m apart side by
                                                     # side, 0.6 m one above the other
    [limits]
    v_max = 1.73
    a_max = 7.0
    thrust_min_g = 0.3
    thrust_max_g = 1.5
    [filter]
    rate_hz = 8.0
    horizon = 50
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from swarmgpt.errors import ConfigError

GRAVITY = 9.81  # m/s²

#: Crazyflie 2.1 defaults (DESIGN §6). Each drone owns an ellipsoid of these semi-axes, so two
#: centres keep ≥ 0.25 m side by side and ≥ 0.6 m one above the other: the separation the paper
#: flew on real Crazyflies (its code's *pairwise* envelope 0.25/0.25/0.6 is twice these).
DEFAULT_RADII = (0.125, 0.125, 0.3)
DEFAULT_V_MAX = 1.73
DEFAULT_A_MAX = 7.0
DEFAULT_THRUST_MIN_G = 0.3
DEFAULT_THRUST_MAX_G = 1.5
DEFAULT_SPACING = 0.6  # m between neighbours in the default layout (> 2 × 0.25 m x/y radius)
DEFAULT_HEIGHT = 1.0  # m, start height of the default layout
#: Free space kept around the default layout when the arena is grown to fit the swarm.
ARENA_MARGIN = 1.5  # m
MIN_ARENA_HEIGHT = 2.5  # m; a grown arena is at least this tall
FLOOR = 0.0  # m; the floor of a grown arena
#: The choreography keeps at least this far above the arena's floor (take-off and landing go
#: lower, to the ground).
FLIGHT_CLEARANCE = 0.1  # m
#: Height of a drone's centre above the floor while it stands on the ground (a Crazyflie 2.1
#: on its motor mounts): default ground spots are at the floor plus this.
GROUND_HEIGHT = 0.02  # m


@dataclasses.dataclass(frozen=True)
class Limits:
    """Physical limits every flown trajectory must respect."""

    v_max: float = DEFAULT_V_MAX  # m/s, speed bound ‖v‖ ≤ v_max
    a_max: float = DEFAULT_A_MAX  # m/s², acceleration bound ‖a‖ ≤ a_max
    thrust_min_g: float = DEFAULT_THRUST_MIN_G  # ‖a + g e_z‖ ≥ thrust_min_g · g
    thrust_max_g: float = DEFAULT_THRUST_MAX_G  # ‖a + g e_z‖ ≤ thrust_max_g · g

    @property
    def thrust_min(self) -> float:
        """Lower bound of ‖a + g e_z‖ in m/s²."""
        return self.thrust_min_g * GRAVITY

    @property
    def thrust_max(self) -> float:
        """Upper bound of ‖a + g e_z‖ in m/s²."""
        return self.thrust_max_g * GRAVITY


@dataclasses.dataclass(frozen=True)
class Arena:
    """Axis-aligned box the drones must stay in, m."""

    min: tuple[float, float, float]
    max: tuple[float, float, float]

    @property
    def lo(self) -> np.ndarray:
        """Lower corner, shape (3,)."""
        return np.asarray(self.min, dtype=float)

    @property
    def hi(self) -> np.ndarray:
        """Upper corner, shape (3,)."""
        return np.asarray(self.max, dtype=float)

    @property
    def size(self) -> np.ndarray:
        """Edge lengths, shape (3,)."""
        return self.hi - self.lo

    @property
    def center(self) -> np.ndarray:
        """Centre point, shape (3,)."""
        return (self.hi + self.lo) / 2


@dataclasses.dataclass(frozen=True)
class FilterSettings:
    """Receding-horizon safety filter settings (DESIGN §6)."""

    rate_hz: float = 8.0  # MPC step rate, also the control rate of the reference
    horizon: int = 50  # steps per solve
    #: Per solve attempt. Most solves need < 50; a drone threading a crowd towards a beat needs
    #: 400–800, and with 200 (DESIGN §6's "realistic cap") it fell back to hovering and missed
    #: beats by up to 3 m (bench/crossings.py: 29 of 32 random plans certified at 200, 32 of 32
    #: at 600).
    max_iterations: int = 600
    max_neighbours: int = 10
    neighbour_factor: float = 1.5  # neighbours within this × envelope are constrained
    #: Before the solves, where the reference lets drones touch, plan smooth offsets for the whole
    #: swarm that keep them apart (:mod:`swarmgpt.safety.spread`); the beats stay where they are.
    spread_crossings: bool = True


@dataclasses.dataclass(frozen=True)
class SwarmConfig:
    """A swarm: start positions, room, collision envelope, limits and filter settings.

    Attributes:
        positions: start positions, shape (n_drones, 3), m.
        arena: the box the drones must stay in.
        radii: semi-axes of each drone's collision/downwash ellipsoid, (rx, ry, rz), m. Two
            drones i, j are separated when ‖(p_i − p_j) / (2·radii)‖ ≥ 1, i.e. their centres
            keep 2·rx side by side and 2·rz one above the other (the Crazyflie firmware's
            per-drone reading; DESIGN's Θ = diag(2·radii), the *pairwise* envelope other tools
            such as axswarm quote).
        limits: speed, acceleration and thrust limits.
        filter: safety-filter settings.
        spacing: preferred distance between neighbouring drones in formations, m.
    """

    positions: np.ndarray
    arena: Arena
    radii: tuple[float, float, float] = DEFAULT_RADII
    limits: Limits = Limits()
    filter: FilterSettings = FilterSettings()
    spacing: float = DEFAULT_SPACING
    ground_positions: np.ndarray | None = None

    @property
    def n_drones(self) -> int:
        return int(self.positions.shape[0])

    @property
    def ground(self) -> np.ndarray:
        """Where each drone stands before take-off, shape (n_drones, 3), m: the config's
        ``[swarm] ground``, else below its start position, :data:`GROUND_HEIGHT` above the
        arena's floor."""
        if self.ground_positions is not None:
            return self.ground_positions
        return default_ground(self.positions, self.arena)

    @property
    def flight_arena(self) -> "Arena":
        """The box the choreography keeps to: the arena with its floor raised by
        :data:`FLIGHT_CLEARANCE` (only take-off and landing go lower)."""
        lo = list(self.arena.min)
        lo[2] += FLIGHT_CLEARANCE
        return Arena(tuple(lo), self.arena.max)  # type: ignore[arg-type]

    @property
    def theta(self) -> np.ndarray:
        """Pairwise separation scale Θ = 2·radii, shape (3,): safe iff ‖(p_i−p_j)/Θ‖ ≥ 1."""
        return 2.0 * np.asarray(self.radii, dtype=float)

    def with_filter(self, **settings: Any) -> "SwarmConfig":
        """This config with some ``[filter]`` settings changed (``FilterSettings`` field names)."""
        return dataclasses.replace(self, filter=dataclasses.replace(self.filter, **settings))

    def to_dict(self) -> dict[str, Any]:
        """A TOML/JSON-ready dict that :func:`config_from_dict` reads back to an equal config."""
        swarm: dict[str, Any] = {"positions": self.positions.tolist(), "spacing": self.spacing}
        if self.ground_positions is not None:
            swarm["ground"] = self.ground_positions.tolist()
        return {
            "swarm": swarm,
            "arena": {"min": list(self.arena.min), "max": list(self.arena.max)},
            "envelope": {"radii": list(self.radii)},
            "limits": dataclasses.asdict(self.limits),
            "filter": dataclasses.asdict(self.filter),
        }

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SwarmConfig) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]  # holds an array


def grid_layout(n_drones: int, spacing: float = DEFAULT_SPACING, height: float = DEFAULT_HEIGHT) -> np.ndarray:
    """Start positions on a near-square grid centred on the origin.

    Returns:
        positions, shape (n_drones, 3), m; row-major, x fastest.
    """
    if n_drones < 1:
        raise ConfigError(f"swarm: need at least one drone, got {n_drones}")
    cols = math.ceil(math.sqrt(n_drones))
    rows = math.ceil(n_drones / cols)
    index = np.arange(n_drones)
    x = (index % cols - (cols - 1) / 2) * spacing
    y = (index // cols - (rows - 1) / 2) * spacing
    return np.stack([x, y, np.full(n_drones, height)], axis=1)


def default_ground(positions: np.ndarray, arena: Arena) -> np.ndarray:
    """Ground spots below ``positions`` (N, 3), :data:`GROUND_HEIGHT` above the arena's floor."""
    return np.column_stack([positions[:, :2], np.full(positions.shape[0], arena.min[2] + GROUND_HEIGHT)])


def arena_for(positions: np.ndarray, margin: float = ARENA_MARGIN) -> Arena:
    """The smallest sensible arena around ``positions`` (shape (N, 3)): the swarm's footprint
    plus ``margin`` on every side, at least ``MIN_ARENA_HEIGHT`` tall."""
    lo = positions.min(axis=0) - margin
    hi = positions.max(axis=0) + margin
    lo[2] = FLOOR
    hi[2] = max(MIN_ARENA_HEIGHT, positions[:, 2].max() + margin)
    # A swarm of a few drones still gets a room big enough to dance in.
    half = np.maximum((hi[:2] - lo[:2]) / 2, 3.0)
    mid = (hi[:2] + lo[:2]) / 2
    lo[:2], hi[:2] = mid - half, mid + half
    return Arena(tuple(round(float(v), 6) for v in lo), tuple(round(float(v), 6) for v in hi))


def _vector3(value: Any, where: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected three numbers, got {value!r}") from None
    if len(out) != 3 or not all(math.isfinite(v) for v in out):
        raise ConfigError(f"{where}: expected three finite numbers, got {value!r}")
    return out  # type: ignore[return-value]


def _positive(value: Any, where: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected a number, got {value!r}") from None
    if not (math.isfinite(out) and out > 0):
        raise ConfigError(f"{where}: must be a positive number, got {value!r}")
    return out


def _same_count(asked: int | None, configured: int, what: str) -> None:
    """A swarm size asked for on the command line must agree with the config's own."""
    if asked is not None and int(asked) != configured:
        raise ConfigError(f"--drones {asked} but {what}: give the same number, or leave one out")


def _envelope_radii(table: dict[str, Any], source: str) -> tuple[float, float, float]:
    """Per-drone radii from ``radii``, or half of a ``pairwise`` envelope (the minimum distance
    between two centres per axis, as axswarm and some other tools give it)."""
    if "radii" in table and "pairwise" in table:
        raise ConfigError(f"{source}: [envelope] gives both radii and pairwise; give one "
                          "(radii = pairwise / 2)")
    if "pairwise" in table:
        pairwise = _vector3(table["pairwise"], f"{source}: envelope.pairwise")
        if min(pairwise) <= 0:
            raise ConfigError(f"{source}: envelope.pairwise must be positive, got {list(pairwise)}")
        return tuple(v / 2 for v in pairwise)  # type: ignore[return-value]
    radii = _vector3(table.get("radii", DEFAULT_RADII), f"{source}: envelope.radii")
    if min(radii) <= 0:
        raise ConfigError(f"{source}: envelope.radii must be positive, got {list(radii)}")
    return radii


_KNOWN_KEYS = {
    "swarm": {"positions", "drones", "spacing", "height", "ground"},
    "arena": {"min", "max"},
    "envelope": {"radii", "pairwise"},
    "limits": {f.name for f in dataclasses.fields(Limits)},
    "filter": {f.name for f in dataclasses.fields(FilterSettings)},
}


def config_from_dict(data: dict[str, Any], drones: int | None = None, source: str = "config") -> SwarmConfig:
    """Build and validate a :class:`SwarmConfig` from TOML-shaped ``data``.

    Args:
        data: tables ``swarm``, ``arena``, ``envelope``, ``limits``, ``filter`` (all optional).
        drones: the swarm size asked for on the command line: a grid layout of this many drones
            when ``data`` sets no size, else it must equal the size ``data`` sets (its
            positions are kept).
        source: name of the input for error messages (a file path).

    Raises:
        ConfigError: unknown keys, malformed values, or a swarm that cannot be flown.
    """
    for table, keys in data.items():
        if table not in _KNOWN_KEYS:
            raise ConfigError(f"{source}: unknown table [{table}] (known: {', '.join(sorted(_KNOWN_KEYS))})")
        if not isinstance(keys, dict):
            raise ConfigError(f"{source}: [{table}] must be a table")
        unknown = set(keys) - _KNOWN_KEYS[table]
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {sorted(unknown)} in [{table}]")

    swarm = data.get("swarm", {})
    spacing = _positive(swarm.get("spacing", DEFAULT_SPACING), f"{source}: swarm.spacing")
    height = _positive(swarm.get("height", DEFAULT_HEIGHT), f"{source}: swarm.height")
    if "positions" in swarm:
        rows = swarm["positions"]
        if not isinstance(rows, list) or not rows:
            raise ConfigError(f"{source}: swarm.positions must be a non-empty list of [x, y, z]")
        positions = np.array([_vector3(r, f"{source}: swarm.positions[{i}]") for i, r in enumerate(rows)])
        _same_count(drones, len(rows), f"{source} lists {len(rows)} positions")
    else:
        count = swarm.get("drones", 10 if drones is None else drones)
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise ConfigError(f"{source}: swarm.drones must be a positive integer (need at least one drone), got {count!r}")
        if "drones" in swarm:
            _same_count(drones, count, f"{source} sets swarm.drones = {count}")
        positions = grid_layout(count, spacing, height)

    radii = _envelope_radii(data.get("envelope", {}), source)

    if "arena" in data:
        arena_table = data["arena"]
        if "min" not in arena_table or "max" not in arena_table:
            raise ConfigError(f"{source}: [arena] needs both min and max")
        arena = Arena(_vector3(arena_table["min"], f"{source}: arena.min"),
                      _vector3(arena_table["max"], f"{source}: arena.max"))
        if np.any(arena.hi <= arena.lo):
            raise ConfigError(f"{source}: arena.max {list(arena.max)} must exceed arena.min {list(arena.min)} on every axis")
    else:
        arena = arena_for(positions)

    limits_table = data.get("limits", {})
    limits = Limits(**{k: _positive(v, f"{source}: limits.{k}") for k, v in limits_table.items()})
    if limits.thrust_min_g >= 1.0 or limits.thrust_max_g <= 1.0:
        raise ConfigError(
            f"{source}: thrust bounds must bracket hover (min < 1 g < max), got "
            f"{limits.thrust_min_g} g .. {limits.thrust_max_g} g")

    filter_table = dict(data.get("filter", {}))
    for key in ("horizon", "max_iterations", "max_neighbours"):
        if key in filter_table:
            value = filter_table[key]
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{source}: filter.{key} must be a positive integer, got {value!r}")
    for key in ("rate_hz", "neighbour_factor"):
        if key in filter_table:
            filter_table[key] = _positive(filter_table[key], f"{source}: filter.{key}")
    if not isinstance(filter_table.get("spread_crossings", True), bool):
        raise ConfigError(f"{source}: filter.spread_crossings must be true or false, "
                          f"got {filter_table['spread_crossings']!r}")
    settings = FilterSettings(**filter_table)

    ground = None
    if "ground" in swarm:
        rows = swarm["ground"]
        if not isinstance(rows, list) or len(rows) != positions.shape[0]:
            raise ConfigError(f"{source}: swarm.ground must list one [x, y, z] per drone "
                              f"({positions.shape[0]}), got {len(rows) if isinstance(rows, list) else rows!r}")
        ground = np.array([_vector3(r, f"{source}: swarm.ground[{i}]") for i, r in enumerate(rows)])

    config = SwarmConfig(positions=positions, arena=arena, radii=radii, limits=limits,
                         filter=settings, spacing=spacing, ground_positions=ground)
    validate(config, source)
    return config


def _check_layout(points: np.ndarray, box: Arena, config: SwarmConfig, what: str, pair: str,
                  source: str) -> None:
    """Every point (N, 3) inside ``box`` and every pair outside each other's envelope; ``what``
    and ``pair`` word the messages ("starts at", "start")."""
    outside = np.where(np.any((points < box.lo) | (points > box.hi), axis=1))[0]
    if outside.size:
        i = int(outside[0])
        raise ConfigError(
            f"{source}: drone {i} {what} {points[i].round(3).tolist()}, outside the arena "
            f"{list(box.min)}..{list(box.max)}"
            + (f" ({outside.size} drones outside)" if outside.size > 1 else ""))
    if points.shape[0] > 1:
        scaled = (points[:, None, :] - points[None, :, :]) / config.theta
        dist = np.linalg.norm(scaled, axis=-1)
        np.fill_diagonal(dist, np.inf)
        i, j = np.unravel_index(np.argmin(dist), dist.shape)
        if dist[i, j] < 1.0:
            raise ConfigError(
                f"{source}: drones {min(i, j)} and {max(i, j)} {pair} "
                f"{np.linalg.norm(points[i] - points[j]):.3f} m apart, inside each other's envelope "
                f"(scaled distance {dist[i, j]:.3f} < 1; radii {list(config.radii)} m)")


def validate(config: SwarmConfig, source: str = "config") -> None:
    """Raise :class:`ConfigError` when the swarm cannot be flown as configured: start positions
    in the arena and apart, ground spots in the arena, apart, and below their take-off heights
    with the air spots above them apart too (the climb is vertical)."""
    pos = config.positions
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 1:
        raise ConfigError(f"{source}: need at least one drone with [x, y, z], got shape {pos.shape}")
    _check_layout(pos, config.arena, config, "starts at", "start", source)
    ground = config.ground
    try:
        _check_layout(ground, config.arena, config, "stands (on the ground) at", "stand on the ground", source)
    except ConfigError as exc:
        if config.ground_positions is not None:
            raise
        raise ConfigError(f"{exc}: the default ground spots lie below the start positions; give "
                          "each drone its own spot in [swarm] ground") from None
    air = np.column_stack([ground[:, :2], pos[:, 2]])
    low = np.flatnonzero(air[:, 2] <= ground[:, 2])
    if low.size:
        i = int(low[0])
        raise ConfigError(f"{source}: drone {i} starts at height {pos[i, 2]:.3f} m, not above its "
                          f"ground spot at {ground[i, 2]:.3f} m")
    _check_layout(air, config.arena, config, "climbs (above its ground spot) to", "climb (above their ground spots) to points", source)


def load_config(path: str | Path | None = None, drones: int | None = None) -> SwarmConfig:
    """Read a TOML config (or the defaults when ``path`` is None).

    Args:
        path: a TOML file, or None for the defaults (10 drones on a grid).
        drones: the swarm size asked for (see :func:`config_from_dict`).
    """
    if path is None:
        return config_from_dict({}, drones=drones, source="default config")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    return config_from_dict(data, drones=drones, source=str(path))


EXAMPLE_CONFIG = '''\
# swarmgpt swarm configuration. Every value is SI (m, s). Every key is optional.

[swarm]
# Start positions of the drones, one [x, y, z] per drone, in metres (z up). Drones are numbered
# from 0 in this order. Instead of positions you can give a count and get a grid layout:
#   drones = 10
#   spacing = 0.6      # metres between neighbours in the grid (and in formations)
#   height = 1.0       # start height of the grid
positions = [[0.0, 0.0, 1.0], [0.6, 0.0, 1.0], [1.2, 0.0, 1.0]]

# Where each drone stands before take-off and after landing, one [x, y, z] per drone; the
# default is below each start position, 2 cm above the floor (the arena's min z).
#   ground = [[0.0, 0.0, 0.02], [0.6, 0.0, 0.02], [1.2, 0.0, 0.02]]

[arena]
# The room the drones must stay in; min z is the floor (take-off and landing reach it, the
# choreography keeps 0.1 m above it). Leave this table out and it grows with the swarm.
min = [-3.0, -3.0, 0.0]
max = [3.0, 3.0, 2.5]

[envelope]
# Semi-axes of each drone's collision ellipsoid (z taller because of the downwash): two drones
# keep 2 x 0.125 = 0.25 m between centres side by side and 2 x 0.3 = 0.6 m one above the other,
# the separation the SwarmGPT paper flew on real Crazyflies. A tool that gives the *pairwise*
# envelope (axswarm's 0.25/0.25/0.6): write `pairwise = [0.25, 0.25, 0.6]` instead of radii.
radii = [0.125, 0.125, 0.3]

[limits]
v_max = 1.73          # m/s, top speed
a_max = 7.0           # m/s², top acceleration
thrust_min_g = 0.3    # ‖a + g‖ ≥ 0.3 g (the drone never free-falls)
thrust_max_g = 1.5    # ‖a + g‖ ≤ 1.5 g

[filter]
rate_hz = 8.0         # safety-filter steps per second
horizon = 50          # steps looked ahead (6.25 s at 8 Hz)
max_iterations = 600  # per solve; crowded crossings need 400–800
spread_crossings = true  # plan crowded crossings for the whole swarm first (beats unchanged)
'''

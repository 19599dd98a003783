"""Fly certified trajectories in crazyflow (JAX + MuJoCo), the simulator the paper uses.

Each drone's onboard Mellinger controller receives a full-state command
``[pos, vel, acc, quat xyzw, body rates]`` at 100 Hz, taken from the dense trajectories; the
physics runs at 500 Hz. The whole rollout runs inside jitted ``lax.scan`` chunks of fixed length,
so one compilation serves every show of the same swarm size (and progress can be reported per
chunk). Contacts are read from MuJoCo's collision detection after every second command (50 Hz).

Simulator fact (measured, see ENVIRONMENT.md): ``cf21B_500`` under state control settles ~8 cm
*above* its z reference because the controller's z integrator saturates. :func:`simulate` measures
that offset on an uncompensated flight of the show's first 10 s and, unless told not to, flies the
show with the commanded z lowered by it, saying so in ``SimResult.notes``.
"""

from __future__ import annotations

import functools
import os
import time
from typing import Callable

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import SimulationError
from swarmgpt.safety.types import Trajectories
from swarmgpt.sim.types import Contact, SimResult

COMMAND_RATE_HZ = 100  # state-command rate streamed to every drone, Hz
PHYSICS_RATE_HZ = 500  # crazyflow dynamics rate, Hz
CHUNK_STEPS = 1000  # command steps per compiled scan chunk (10 s of show)
#: Contacts are detected after every 2nd command (50 Hz): drones closing at 2 v_max = 3.5 m/s
#: stay in contact (sphere radii 2 × 0.086 m) for ~0.1 s, and collision detection costs ~4× the
#: flight dynamics at 100 drones.
CONTACT_EVERY = 2
SETTLE_S = 1.0  # z-offset measurement ignores the first second (integrator wind-up)

#: ``progress(fraction in [0, 1], message)``
Progress = Callable[[float, str], None]


class _Simulator:
    """A built crazyflow scene for one swarm size and its compiled chunk function."""

    def __init__(self, n_drones: int):
        os.environ.setdefault("SCIPY_ARRAY_API", "1")  # crazyflow refuses scipy without it
        import jax
        import jax.numpy as jnp
        from crazyflow import Sim
        from crazyflow.control import Control
        from crazyflow.drones import Drone
        from crazyflow.sim.functional import state_control
        from mujoco import mjx

        sim = Sim(n_worlds=1, n_drones=n_drones, drone=Drone.cf21B_500, control=Control.state,
                  freq=PHYSICS_RATE_HZ, state_freq=COMMAND_RATE_HZ, device="cpu")
        self.n_drones = n_drones
        self.template = sim.data
        self.mjx_data = sim.mjx_data
        model = sim.mjx_model
        step = sim._step  # crazyflow's own jitted pipeline (control → dynamics → integration)
        substeps = PHYSICS_RATE_HZ // COMMAND_RATE_HZ
        mj_model = sim.mj_model
        self.geom_body = [mj_model.body(int(b)).name for b in mj_model.geom_bodyid]

        def flight_step(data, command):
            data = step(state_control(data, command), n_steps=substeps)
            return data, (data.states.pos[0], data.states.vel[0])

        def collide(data, mjx_data):
            """Place the drone bodies and run MJX collision detection (crazyflow's own sync also
            updates cameras and lights for rendering, which costs a third more here)."""
            ids = data.core.drone_mocap_ids
            quat_wxyz = jnp.roll(data.states.quat, 1, axis=-1)  # MuJoCo wants w first
            placed = mjx_data.replace(mocap_pos=mjx_data.mocap_pos.at[:, ids].set(data.states.pos),
                                      mocap_quat=mjx_data.mocap_quat.at[:, ids].set(quat_wxyz))
            placed = jax.vmap(mjx.kinematics, in_axes=(None, 0))(model, placed)
            placed = jax.vmap(mjx.collision, in_axes=(None, 0))(model, placed)
            # With jax_enable_x64 on (the safety stage turns it on) MJX returns int64 geom ids
            # into int32 buffers; scan needs the carry's dtypes unchanged.
            return jax.tree.map(lambda new, old: new.astype(old.dtype), placed, mjx_data)

        def contact_step(carry, commands):
            data, mjx_data = carry
            data, states = jax.lax.scan(flight_step, data, commands)
            mjx_data = collide(data, mjx_data)
            contact = mjx_data._impl.contact
            return (data, mjx_data), (states, contact.dist[0] < 0, contact.geom1[0],
                                      contact.geom2[0])

        def chunk(data, mjx_data, commands):
            groups = commands.reshape(CHUNK_STEPS // CONTACT_EVERY, CONTACT_EVERY, *commands.shape[1:])
            carry, ((pos, vel), touching, g1, g2) = jax.lax.scan(contact_step, (data, mjx_data), groups)
            return carry, (pos.reshape(CHUNK_STEPS, *pos.shape[2:]),
                           vel.reshape(CHUNK_STEPS, *vel.shape[2:]), touching, g1, g2)

        # Compiled ahead of time so that rollouts time only the flight, not the compilation.
        self.dtype = self.template.states.pos.dtype
        block = jax.ShapeDtypeStruct((CHUNK_STEPS, 1, n_drones, 16), self.dtype)
        self._chunk = jax.jit(chunk).lower(self.template, self.mjx_data, block).compile()
        self._jnp = jnp

    def initial(self, pos: np.ndarray, vel: np.ndarray):
        """Fresh sim data with the drones at ``pos``/``vel`` (N, 3) and controllers at rest."""
        jnp = self._jnp
        states = self.template.states.replace(
            pos=jnp.asarray(pos[None], dtype=self.template.states.pos.dtype),
            vel=jnp.asarray(vel[None], dtype=self.template.states.vel.dtype))
        return self.template.replace(states=states)

    def run(self, commands: np.ndarray, pos0: np.ndarray, vel0: np.ndarray,
            progress: Progress, label: str):
        """Roll out ``commands`` (K, N, 16) from ``pos0``/``vel0`` (N, 3).

        Returns:
            pos, vel: (N, K, 3), the state after each command's 10 ms;
            contacts: list of (command index, geom1, geom2), checked after every
            ``CONTACT_EVERY``-th command.
        """
        n_steps = commands.shape[0]
        n_chunks = max(1, -(-n_steps // CHUNK_STEPS))
        padded = np.concatenate(
            [commands, np.repeat(commands[-1:], n_chunks * CHUNK_STEPS - n_steps, axis=0)])
        carry = (self.initial(pos0, vel0), self.mjx_data)
        pos_parts, vel_parts, contacts = [], [], []
        for c in range(n_chunks):
            block = self._jnp.asarray(padded[c * CHUNK_STEPS:(c + 1) * CHUNK_STEPS, None],
                                      dtype=self.dtype)
            carry, (pos, vel, touching, g1, g2) = self._chunk(*carry, block)
            pos_parts.append(np.asarray(pos))
            vel_parts.append(np.asarray(vel))
            k, slot = np.nonzero(np.asarray(touching))
            g1, g2 = np.asarray(g1), np.asarray(g2)
            contacts += [(c * CHUNK_STEPS + (int(i) + 1) * CONTACT_EVERY - 1, int(g1[i, s]),
                          int(g2[i, s])) for i, s in zip(k, slot)]
            progress((c + 1) / n_chunks,
                     f"{label}: {min((c + 1) * CHUNK_STEPS, n_steps)}/{n_steps} steps")
        pos = np.concatenate(pos_parts)[:n_steps].transpose(1, 0, 2).astype(float)
        vel = np.concatenate(vel_parts)[:n_steps].transpose(1, 0, 2).astype(float)
        return pos, vel, [c for c in contacts if c[0] < n_steps]


@functools.lru_cache(maxsize=4)
def _simulator(n_drones: int) -> _Simulator:
    return _Simulator(n_drones)


def resample(t: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values`` (N, T, 3) sampled at ``t`` (T,) onto ``t_new`` (K,).

    Returns:
        shape (N, K, 3).
    """
    index = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, t.size - 2)
    span = t[index + 1] - t[index]
    w = np.clip((t_new - t[index]) / span, 0.0, 1.0)[None, :, None]
    return values[:, index] * (1 - w) + values[:, index + 1] * w


def state_commands(pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """crazyflow's 16-value state command per drone and step, yaw 0 and no body rates.

    Args:
        pos, vel, acc: shape (N, K, 3), m, m/s, m/s².

    Returns:
        shape (K, N, 16): ``[x, y, z, vx, vy, vz, ax, ay, az, qx, qy, qz, qw, wx, wy, wz]``.
    """
    n, k, _ = pos.shape
    commands = np.zeros((k, n, 16))
    commands[..., 0:3] = pos.transpose(1, 0, 2)
    commands[..., 3:6] = vel.transpose(1, 0, 2)
    commands[..., 6:9] = acc.transpose(1, 0, 2)
    commands[..., 12] = 1.0  # identity quaternion (x, y, z, w)
    return commands


def _check(trajectories: Trajectories, config: SwarmConfig) -> None:
    if trajectories.n_drones != config.n_drones:
        raise SimulationError(f"trajectories: {trajectories.n_drones} drones, but the swarm "
                              f"config has {config.n_drones}")
    t = np.asarray(trajectories.t)
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0):
        raise SimulationError(f"trajectories: need at least 2 strictly increasing sample times, "
                              f"got {t.size}")
    if t[-1] - t[0] < 2.0 / COMMAND_RATE_HZ:
        raise SimulationError(f"trajectories: {t[-1] - t[0]:.3f} s is too short to simulate")
    for name in ("pos", "vel", "acc"):
        values = np.asarray(getattr(trajectories, name))
        if values.shape != (trajectories.n_drones, t.size, 3):
            raise SimulationError(f"trajectories.{name}: shape {values.shape}, expected "
                                  f"({trajectories.n_drones}, {t.size}, 3)")
        if not np.all(np.isfinite(values)):
            raise SimulationError(f"trajectories.{name}: contains NaN or infinite values")


#: A drone whose trajectory is this close to a ground spot stands there (touches the floor) by
#: design.
STANDING_M = 0.05


def _standing(contact: Contact, t: np.ndarray, ref_pos: np.ndarray, config: SwarmConfig) -> bool:
    """Whether ``contact`` is a drone on the floor (``world``) where its trajectory stands on a
    ground spot (before take-off, after landing): expected, not a collision. A drone that meets
    the floor anywhere else crashed. ``ref_pos`` (N, T, 3) at times ``t`` (T,)."""
    if "world" not in contact.bodies:
        return False
    drone = next(b for b in contact.bodies if b != "world")
    n = int(drone.split(":")[1])
    k = min(int(np.searchsorted(t, contact.t)), t.size - 1)
    return bool(np.linalg.norm(config.ground - ref_pos[n, k], axis=1).min() <= STANDING_M)


def simulate(trajectories: Trajectories, config: SwarmConfig, progress: Progress | None = None,
             compensate_z: bool = True) -> SimResult:
    """Fly ``trajectories`` in crazyflow and measure how well the drones follow them.

    Args:
        trajectories: the certified show; its dense ``pos``/``vel``/``acc`` are resampled to the
            100 Hz command rate.
        config: the swarm (its size must match the trajectories).
        progress: called as ``progress(fraction, message)`` after every 10 s chunk.
        compensate_z: lower the commanded z by the simulator's steady z offset (an artefact of
            crazyflow's controller model), measured first on an uncompensated flight of the
            show's first 10 s; without it the offset is measured on the flight itself. Either
            way it is reported.

    Returns:
        the simulated states, tracking errors against the trajectories, contacts and notes.

    Raises:
        SimulationError: mismatched swarm size, too few samples, or non-finite values.
    """
    _check(trajectories, config)
    t_src = np.asarray(trajectories.t, dtype=float)
    n_steps = int(np.floor((t_src[-1] - t_src[0]) * COMMAND_RATE_HZ + 1e-9)) + 1
    t = t_src[0] + np.arange(n_steps) / COMMAND_RATE_HZ
    ref_pos = resample(t_src, np.asarray(trajectories.pos, dtype=float), t)
    ref_vel = resample(t_src, np.asarray(trajectories.vel, dtype=float), t)
    ref_acc = resample(t_src, np.asarray(trajectories.acc, dtype=float), t)
    commands = state_commands(ref_pos, ref_vel, ref_acc)[:-1]  # the last sample is only a target

    # With compensation, the offset is measured on an uncompensated flight of the first chunk
    # (it is a steady property of the simulated controller), then the whole show is flown once.
    calibration_steps = min(commands.shape[0], CHUNK_STEPS) if compensate_z else 0
    total_steps = calibration_steps + commands.shape[0]
    if progress is not None:
        progress(0.0, f"building crazyflow scene for {config.n_drones} drones")
    simulator = _simulator(config.n_drones)

    def fly(steps: int, z_shift: float, done_before: int, label: str):
        def chunk_done(fraction: float, message: str) -> None:
            if progress is not None:
                progress((done_before + fraction * steps) / total_steps, message)

        shifted = commands[:steps].copy()
        shifted[..., 2] -= z_shift
        pos, vel, touching = simulator.run(shifted, ref_pos[:, 0], ref_vel[:, 0], chunk_done, label)
        pos = np.concatenate([ref_pos[:, :1], pos], axis=1)  # the start state is exact
        vel = np.concatenate([ref_vel[:, :1], vel], axis=1)
        return pos, vel, touching

    def measured_z_offset(pos: np.ndarray) -> float:
        window = t[:pos.shape[1]] - t[0]
        settled = window >= min(SETTLE_S, window[-1] / 2)
        return float(np.median(pos[:, settled, 2] - ref_pos[:, :pos.shape[1]][:, settled, 2]))

    started = time.perf_counter()
    if compensate_z:
        calibration, _, _ = fly(calibration_steps, 0.0, 0, "measuring the simulator's z offset")
        z_offset = measured_z_offset(calibration)
        pos, vel, touching = fly(commands.shape[0], z_offset, calibration_steps, "simulating")
        notes = [f"crazyflow cf21B_500 under state control flew {z_offset * 100:+.1f} cm in z "
                 f"relative to its reference (median over {SETTLE_S:.0f}–"
                 f"{calibration_steps / COMMAND_RATE_HZ:.0f} s of an uncompensated flight; a "
                 f"controller model mismatch in the simulator)",
                 f"z compensation: commanded z lowered by {z_offset * 100:.1f} cm; the errors are "
                 f"for this compensated flight against the uncompensated trajectories"]
    else:
        pos, vel, touching = fly(commands.shape[0], 0.0, 0, "simulating")
        z_offset = measured_z_offset(pos)
        notes = [f"crazyflow cf21B_500 under state control flew {z_offset * 100:+.1f} cm in z "
                 f"relative to its reference (median after {SETTLE_S:.0f} s; a controller model "
                 f"mismatch in the simulator); not compensated"]
    wall = time.perf_counter() - started

    error = np.linalg.norm(pos - ref_pos, axis=-1)
    found = sorted({Contact(float(t[k + 1]), tuple(sorted((simulator.geom_body[g1],
                                                            simulator.geom_body[g2]))))
                    for k, g1, g2 in touching}, key=lambda c: (c.t, c.bodies))
    contacts = [c for c in found if not _standing(c, t, ref_pos, config)]
    if len(contacts) < len(found):
        notes.append(f"{len(found) - len(contacts)} contact samples of drones standing on the floor "
                     f"where the show has them on the ground (before take-off, after landing); "
                     f"not counted as contacts")
    if progress is not None:
        progress(1.0, f"simulated {t[-1] - t[0]:.1f} s: mean tracking error "
                      f"{error.mean() * 100:.1f} cm, {len(contacts)} contact samples")
    return SimResult(
        rate_hz=float(COMMAND_RATE_HZ), t=t, pos=pos, vel=vel, reference=ref_pos,
        error_mean_m=error.mean(axis=1), error_max_m=error.max(axis=1),
        error_overall_mean_m=float(error.mean()), error_overall_max_m=float(error.max()),
        error_overall_std_m=float(error.std()), z_offset_m=z_offset, z_compensated=compensate_z,
        contacts=tuple(contacts), notes=tuple(notes), wall_s=wall)

"""Projections onto the constraint sets of the alternating-minimisation solver.

Each takes a stack of 3-vectors, shape (..., 3) (or any shape for the box), and returns the
nearest point of the set; ``axis`` puts the components on another axis (the solver stores them
first, each component a contiguous row). They are pure jax.numpy functions and also accept
numpy arrays.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: Below this norm a vector has no direction; the outside-of-ball projection then pushes along +z.
_TINY = 1e-12


def _squared_norm(v, axis):
    # A sum of the three squares, not a reduction: XLA then fuses it into each loop that needs it.
    return sum(jax.lax.slice_in_dim(v, i, i + 1, axis=axis) ** 2 for i in range(3))


def _unit_z(v, axis):
    """e_z, shaped to broadcast against ``v`` with its components on ``axis``."""
    shape = [1] * v.ndim
    shape[axis] = 3
    return jnp.array([0.0, 0.0, 1.0]).reshape(shape)


# The two projections below scale each vector by one factor, from one square root: under jax.jit
# that is one loop over the vectors and one over the components.


def project_annulus(v, inner, outer, axis=-1):
    """Nearest point of the shell inner ≤ ‖v‖ ≤ outer (thrust on a + g e_z; with inner = 0 the
    ball of speed and acceleration); a zero vector goes to the inner sphere along +z."""
    squared = _squared_norm(v, axis)
    n = jnp.sqrt(squared)
    return jnp.where(squared > _TINY**2, v * (jnp.clip(n, inner, outer) / jnp.maximum(n, _TINY)),
                     inner * _unit_z(v, axis))


def project_outside_unit_ball(v, swerve=0.0, axis=-1):
    """A point of ‖v‖ ≥ 1 (collision, in Θ-scaled coordinates) for each v; a zero vector goes to +z.

    With ``swerve = 0`` it is the nearest point (radially out). A head-on pair is symmetric: the
    radial push only stops both drones on their common line. ``swerve > 0`` turns the push of a
    point inside the ball towards e_z × v (both drones of a pair swerve to their right, i.e. to
    opposite sides), which lets the pair pass instead of deadlocking: the push is the unit
    vector along v + swerve · e_z × v (as e_z × v ⊥ v, its squared length is
    ‖v‖² + swerve² ‖e_z × v‖²).
    """
    squared = _squared_norm(v, axis)
    e_z = _unit_z(v, axis)
    right = jnp.cross(e_z, v, axisa=axis, axisb=axis, axisc=axis)
    push = (v + swerve * right) / jnp.sqrt(squared + swerve**2 * _squared_norm(right, axis))
    return jnp.where(squared >= 1.0, v, jnp.where(squared > _TINY**2, push, e_z))


def project_box(v, lo, hi):
    """Nearest point of the box lo ≤ v ≤ hi (component-wise; lo/hi broadcast against v)."""
    return jnp.clip(v, lo, hi)

"""Scalar quaternion kernels for hrca's numba code: the formulas of `hrca.geometry.quaternion`,
one quaternion at a time.

A quaternion is a 4-tuple of floats (w, x, y, z), a vector a 3-tuple; every kernel takes and
returns tuples, so it allocates nothing. `quat_of` and `vector_of` read an array (row) into a
tuple; a tuple is written back with ``out[0], out[1], out[2] = v``. The kernels are compiled
with ``inline="always"``: numba inlines them into the caller, where they cost their
arithmetic and nothing else. The DMP integrators (`hrca.dmp.integrators`) and the KTC
(`hrca.control.admittance`) use them.

`log` is *not* sign-aware: it takes the quaternion as given (half-angle in [0, π]), which the
quaternion DMP of Ude et al. needs; ``log(canonical(q))`` is the sign-aware logarithm that
`hrca.geometry.quat_log` computes. `exp` and `log` use the half-angle convention of
`hrca.geometry.quat_exp` / `quat_log`: ``exp(v)`` rotates by 2‖v‖, ``2 log q`` is the rotation
vector.

Small-angle branches (the only points where the closed forms divide 0 by 0):

- `exp`: ``sin a / a`` is computed directly for a = ‖v‖ ≥ `EXP_SERIES_BELOW` = 1e-8 (no
  cancellation: sin is accurate to an ulp relative to its small argument); below, its series
  ``1 − a²/6`` is used, whose first omitted term a⁴/120 < 1e-34 is far below rounding, and
  which is 1.0 there to double precision, so the two branches meet without a step.
- `log`: ``atan2(‖u‖, w) / ‖u‖`` for ‖u‖ ≥ `LOG_LIMIT_BELOW` = 1e-12; below, with w > 0, its
  limit ``1 / w`` (the next term is ‖u‖²/(3w²) < 1e-24 relative); for u = 0 exactly and
  w ≤ 0 (a full turn, q = −1, which has no axis) the result is 0.

Numba's on-disk cache of a user of these kernels does not notice an edit here: after changing
a kernel, delete the users' cached code (``__pycache__/*.nbi``, ``*.nbc``) or touch their files.
"""

from __future__ import annotations

import math

from numba import njit

#: Below this ‖v‖ [rad], `exp` uses the series of sin(a)/a (see the module docstring).
EXP_SERIES_BELOW = 1e-8
#: Below this norm of the vector part, `log` uses the limit 1/w (see the module docstring).
LOG_LIMIT_BELOW = 1e-12


@njit(cache=True, inline="always")
def quat_of(a):
    """The quaternion held by an array.

    Parameters
    ----------
    a : array, shape (4,)
        (w, x, y, z).

    Returns
    -------
    tuple of 4 float
    """
    return (a[0], a[1], a[2], a[3])


@njit(cache=True, inline="always")
def vector_of(a):
    """The vector held by an array.

    Parameters
    ----------
    a : array, shape (3,)

    Returns
    -------
    tuple of 3 float
    """
    return (a[0], a[1], a[2])


@njit(cache=True, inline="always")
def multiply(a, b):
    """Hamilton product a ∗ b (the rotation b, then a).

    Parameters
    ----------
    a, b : tuple of 4 float
        Quaternions (w, x, y, z).

    Returns
    -------
    tuple of 4 float
    """
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@njit(cache=True, inline="always")
def conjugate(q):
    """Conjugate q̄ = (w, −x, −y, −z): the inverse rotation of a unit quaternion.

    Parameters
    ----------
    q : tuple of 4 float

    Returns
    -------
    tuple of 4 float
    """
    return (q[0], -q[1], -q[2], -q[3])


@njit(cache=True, inline="always")
def canonical(q):
    """The sign of q with w ≥ 0 (the same rotation).

    Parameters
    ----------
    q : tuple of 4 float

    Returns
    -------
    tuple of 4 float
        q if w ≥ 0, else −q.
    """
    if q[0] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


@njit(cache=True, inline="always")
def normalize(q):
    """q / ‖q‖ (for a non-zero q; against rounding drift of unit quaternions).

    Parameters
    ----------
    q : tuple of 4 float

    Returns
    -------
    tuple of 4 float
    """
    q0, q1, q2, q3 = q
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return (q0 / norm, q1 / norm, q2 / norm, q3 / norm)


@njit(cache=True, inline="always")
def cross(a, b):
    """Cross product a × b.

    Parameters
    ----------
    a, b : tuple of 3 float

    Returns
    -------
    tuple of 3 float
    """
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


@njit(cache=True, inline="always")
def rotate(q, v):
    """R(q) v: the vector v turned by the unit quaternion q.

    Computed as ``v + w t + u × t`` with ``t = 2 u × v`` (q = (w, u)), as `quat_rotate`.

    Parameters
    ----------
    q : tuple of 4 float
        Unit quaternion (w, x, y, z).
    v : tuple of 3 float

    Returns
    -------
    tuple of 3 float
    """
    w = q[0]
    u = (q[1], q[2], q[3])
    c = cross(u, v)
    t = (2.0 * c[0], 2.0 * c[1], 2.0 * c[2])
    d = cross(u, t)
    return (v[0] + w * t[0] + d[0], v[1] + w * t[1] + d[1], v[2] + w * t[2] + d[2])


@njit(cache=True, inline="always")
def rotate_inverse(q, v):
    """R(q)ᵀ v: the vector v turned back by the unit quaternion q.

    Parameters
    ----------
    q : tuple of 4 float
        Unit quaternion (w, x, y, z).
    v : tuple of 3 float

    Returns
    -------
    tuple of 3 float
    """
    return rotate(conjugate(q), v)


@njit(cache=True, inline="always")
def exp(v):
    """Exponential: the unit quaternion of a rotation by 2‖v‖ about v.

    Parameters
    ----------
    v : tuple of 3 float
        Half the rotation vector [rad].

    Returns
    -------
    tuple of 4 float
        ``(cos ‖v‖, sin ‖v‖ · v / ‖v‖)``; the series below `EXP_SERIES_BELOW`.
    """
    v0, v1, v2 = v
    angle = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    sinc = 1.0 - angle * angle / 6.0 if angle < EXP_SERIES_BELOW else math.sin(angle) / angle
    return (math.cos(angle), sinc * v0, sinc * v1, sinc * v2)


@njit(cache=True, inline="always")
def log(q):
    """Logarithm of the unit quaternion q as given (not sign-aware): θ u for q = (cos θ,
    sin θ u), θ in [0, π].

    Parameters
    ----------
    q : tuple of 4 float
        Unit quaternion (w, x, y, z); ``log(canonical(q))`` is the shortest rotation.

    Returns
    -------
    tuple of 3 float
        Half the rotation vector [rad]; the limit v / w below `LOG_LIMIT_BELOW`, 0 for q = −1.
    """
    w, x, y, z = q
    norm = math.sqrt(x * x + y * y + z * z)
    if norm < LOG_LIMIT_BELOW and w > 0.0:
        scale = 1.0 / w
    elif norm == 0.0:
        scale = 0.0
    else:
        scale = math.atan2(norm, w) / norm
    return (scale * x, scale * y, scale * z)

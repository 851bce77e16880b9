"""Compiled integrators of the DMP transformation systems (numba, batched over B).

Position (any dimension): the transformation system ``τ ż = α_z(β_z(g − y) − z) + f``,
``τ ẏ = z`` is linear and time-invariant, so it is discretised *exactly* for a forcing term
that is linear between integration samples (first-order hold).

Orientation (Ude et al. 2014): ``τ η̇ = α_z(β_z 2 log(g ∗ q̄) − η) + f``, ``τ q̇ = ½ η ∗ q`` is
integrated with the second-order Runge–Kutta–Munthe-Kaas method on the unit quaternions,
using the exponential map, with substeps of at most MAX_SUBSTEP · τ; q is renormalised after
each update against rounding. The quaternion algebra is that of `hrca.geometry._kernels`.

Also here: `rotation_errors`, the compiled residual of the quaternion fit.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.linalg import expm

from hrca.geometry._kernels import canonical, conjugate, exp, log, multiply, normalize, quat_of

#: Largest RKMK substep of the orientation integrator, as a fraction of τ.
MAX_SUBSTEP = 1e-3


@lru_cache(maxsize=64)
def linear_step(alpha_z: float, beta_z: float, tau: float, h: float) -> tuple[NDArray, ...]:
    """Exact one-step map of the error system over a step with first-order-hold forcing.

    The state is x = (y − g, z); ``x[k+1] = Φ x[k] + Γ0 f[k] + Γ1 f[k+1]`` holds exactly when
    f is linear on the step. Cached; the arrays are read-only.

    Parameters
    ----------
    alpha_z, beta_z : float
        Gains of the transformation system.
    tau : float
        Temporal scaling τ [s].
    h : float
        Step length [s].

    Returns
    -------
    tuple of ndarray
        Φ (2, 2), Γ0 (2,), Γ1 (2,).
    """
    a = np.array([[0.0, 1.0 / tau], [-alpha_z * beta_z / tau, -alpha_z / tau]])
    b = np.array([0.0, 1.0 / tau])
    # Augmented with the forcing u and its slope v: d/dt (x, u, v) = M (x, u, v).
    m = np.zeros((4, 4))
    m[:2, :2] = a
    m[:2, 2] = b
    m[2, 3] = 1.0
    e = expm(m * h)
    ramp = e[:2, 3] / h
    maps = e[:2, :2].copy(), e[:2, 2] - ramp, ramp
    for array in maps:
        array.setflags(write=False)  # cached: shared by every caller
    return maps


def linear_rollout(
    times: NDArray,
    tau: float,
    alpha_z: float,
    beta_z: float,
    starts: NDArray,
    goals: NDArray,
    forcing: NDArray,
) -> tuple[NDArray, NDArray]:
    """Roll out the linear transformation system, starting at rest.

    Steps that differ by less than 1 ps share one map.

    Parameters
    ----------
    times : ndarray, shape (N,)
        Sample times [s].
    tau : float
        Temporal scaling τ [s].
    alpha_z, beta_z : float
        Gains of the transformation system.
    starts, goals : ndarray, shape (B, n)
        Start and goal of each movement.
    forcing : ndarray, shape (N, n)
        f at the samples, linear in between.

    Returns
    -------
    positions : ndarray, shape (B, N, n)
    velocities : ndarray, shape (B, N, n)
        [units/s].
    """
    lengths, which = np.unique(np.round(np.diff(times), 12), return_inverse=True)
    maps = np.stack([np.column_stack(linear_step(alpha_z, beta_z, tau, float(h))) for h in lengths])
    positions = np.empty((starts.shape[0], times.size, starts.shape[1]))
    velocities = np.empty_like(positions)
    integrate_linear(
        maps,
        which.astype(np.int64),
        tau,
        np.ascontiguousarray(starts),
        np.ascontiguousarray(goals),
        np.ascontiguousarray(forcing),
        positions,
        velocities,
    )
    return positions, velocities


@njit(cache=True)
def integrate_linear(maps, which, tau, starts, goals, forcing, positions, velocities):
    """Roll out the linear transformation system for B movements of dimension n.

    Parameters
    ----------
    maps : array, shape (M, 2, 4)
        ``[Φ | Γ0 | Γ1]`` of `linear_step` for each distinct step length.
    which : array of int64, shape (N − 1,)
        The map of each step.
    tau : float
        Temporal scaling τ [s].
    starts, goals : array, shape (B, n)
    forcing : array, shape (N, n)
        f at the samples.
    positions : array, shape (B, N, n)
        Written: y.
    velocities : array, shape (B, N, n)
        Written: z / τ.
    """
    n_batch, n_dims = starts.shape
    n_steps = forcing.shape[0] - 1
    for b in range(n_batch):
        for d in range(n_dims):
            g = goals[b, d]
            e = starts[b, d] - g
            z = 0.0
            positions[b, 0, d] = e + g
            velocities[b, 0, d] = 0.0
            for k in range(n_steps):
                m = maps[which[k]]
                f0 = forcing[k, d]
                f1 = forcing[k + 1, d]
                e_next = m[0, 0] * e + m[0, 1] * z + m[0, 2] * f0 + m[0, 3] * f1
                z = m[1, 0] * e + m[1, 1] * z + m[1, 2] * f0 + m[1, 3] * f1
                e = e_next
                positions[b, k + 1, d] = e + g
                velocities[b, k + 1, d] = z / tau


@njit(cache=True, inline="always")
def _rotation_vector_to_goal(g, q, shortest):
    """2 log(g ∗ q̄): the rotation vector [rad] (base frame) from q to g.

    Parameters
    ----------
    g, q : tuple of 4 float
        Unit quaternions (w, x, y, z).
    shortest : bool
        The sign-aware rotation (angle ≤ π); otherwise the signs of g and q decide, as in
        Ude et al., and the angle reaches 2π, so that a movement demonstrated through more
        than half a turn keeps its way round.

    Returns
    -------
    tuple of 3 float
    """
    r = multiply(g, conjugate(q))
    if shortest:
        r = canonical(r)
    v0, v1, v2 = log(r)
    return 2.0 * v0, 2.0 * v1, 2.0 * v2


@njit(cache=True, inline="always")
def _rotate_by(omega, step, q):
    """exp(step/2 · ω) ∗ q, renormalised: q turned by the rotation vector step · ω.

    Parameters
    ----------
    omega : tuple of 3 float
        Angular velocity ω [rad/s] (base frame).
    step : float
        Time step [s].
    q : tuple of 4 float
        Unit quaternion (w, x, y, z).

    Returns
    -------
    tuple of 4 float
    """
    half = 0.5 * step
    turn = exp((half * omega[0], half * omega[1], half * omega[2]))
    return normalize(multiply(turn, q))


@njit(cache=True, inline="always")
def _eta_rate(forcing, k, fraction, g, gains, q, eta):
    """η̇ = (α_z (β_z 2 log(g ∗ q̄) − η) + f) / τ, with f linear between samples k and k + 1.

    Parameters
    ----------
    forcing : array, shape (N, 3)
        f at the samples.
    k : int
        The sample interval.
    fraction : float
        How far into it, in [0, 1).
    g, q : tuple of 4 float
        Goal and current unit quaternions.
    gains : tuple of 3 float
        (τ [s], α_z, β_z).
    eta : tuple of 3 float
        η = τ ω [rad].

    Returns
    -------
    tuple of 3 float
        η̇ [rad/s].
    """
    tau, alpha_z, beta_z = gains
    e0, e1, e2 = _rotation_vector_to_goal(g, q, False)
    f0 = forcing[k, 0] + fraction * (forcing[k + 1, 0] - forcing[k, 0])
    f1 = forcing[k, 1] + fraction * (forcing[k + 1, 1] - forcing[k, 1])
    f2 = forcing[k, 2] + fraction * (forcing[k + 1, 2] - forcing[k, 2])
    return (
        (alpha_z * (beta_z * e0 - eta[0]) + f0) / tau,
        (alpha_z * (beta_z * e1 - eta[1]) + f1) / tau,
        (alpha_z * (beta_z * e2 - eta[2]) + f2) / tau,
    )


@njit(cache=True)
def integrate_quaternion(
    times, tau, alpha_z, beta_z, n_substeps, start, goal, forcing, quaternions, etas
):
    """Roll out the quaternion DMP of Ude et al. for B movements (RKMK2 with substeps).

    The movement starts at rest; f is linear between the samples.

    Parameters
    ----------
    times : array, shape (N,)
        Sample times [s].
    tau : float
        Temporal scaling τ [s].
    alpha_z, beta_z : float
        Gains of the transformation system.
    n_substeps : int
        RKMK2 steps per sample interval.
    start, goal : array, shape (B, 4)
        Unit quaternions (w, x, y, z).
    forcing : array, shape (N, 3)
        f at the samples.
    quaternions : array, shape (B, N, 4)
        Written: the unit quaternions (w, x, y, z) at the samples.
    etas : array, shape (B, N, 3)
        Written: η = τ ω, ω the angular velocity in the base frame [rad/s].
    """
    n_batch = start.shape[0]
    n_samples = times.shape[0]
    gains = (tau, alpha_z, beta_z)
    for b in range(n_batch):
        g = quat_of(goal[b])
        q = quat_of(start[b])
        eta = (0.0, 0.0, 0.0)
        quaternions[b, 0, 0], quaternions[b, 0, 1], quaternions[b, 0, 2], quaternions[b, 0, 3] = q
        etas[b, 0, 0] = etas[b, 0, 1] = etas[b, 0, 2] = 0.0
        for k in range(n_samples - 1):
            h = (times[k + 1] - times[k]) / n_substeps
            for j in range(n_substeps):
                # Stage 1 at the start of the substep, stage 2 at its midpoint.
                n0, n1, n2 = eta
                d0, d1, d2 = _eta_rate(forcing, k, j / n_substeps, g, gains, q, eta)
                mid_q = _rotate_by((n0 / tau, n1 / tau, n2 / tau), 0.5 * h, q)
                h0, h1, h2 = n0 + 0.5 * h * d0, n1 + 0.5 * h * d1, n2 + 0.5 * h * d2
                mid_eta = (h0, h1, h2)
                d0, d1, d2 = _eta_rate(forcing, k, (j + 0.5) / n_substeps, g, gains, mid_q, mid_eta)
                q = _rotate_by((h0 / tau, h1 / tau, h2 / tau), h, q)
                eta = (n0 + h * d0, n1 + h * d1, n2 + h * d2)
            row = quaternions[b, k + 1]
            row[0], row[1], row[2], row[3] = q
            row = etas[b, k + 1]
            row[0], row[1], row[2] = eta


@njit(cache=True)
def rotation_errors(targets, quaternions):
    """2 log(t ∗ q̄): the shortest rotation vectors [rad] (base frame) that turn unit
    quaternions onto targets.

    Parameters
    ----------
    targets, quaternions : array, shape (N, 4)
        Unit quaternions (w, x, y, z).

    Returns
    -------
    array, shape (N, 3)
    """
    out = np.empty((targets.shape[0], 3))
    for k in range(targets.shape[0]):
        g, q = quat_of(targets[k]), quat_of(quaternions[k])
        out[k, 0], out[k, 1], out[k, 2] = _rotation_vector_to_goal(g, q, True)
    return out

"""Compiled integrators of the DMP transformation systems (numba, batched over B).

Position (any dimension): the transformation system ``τ ż = α_z(β_z(g − y) − z) + f``,
``τ ẏ = z`` is linear and time-invariant, so it is discretised *exactly* for a forcing term
that is linear between integration samples (first-order hold).

Orientation (Ude et al. 2014): ``τ η̇ = α_z(β_z 2 log(g ∗ q̄) − η) + f``, ``τ q̇ = ½ η ∗ q`` is
integrated with the second-order Runge–Kutta–Munthe-Kaas method on the unit quaternions,
using the exponential map, with substeps of at most MAX_SUBSTEP · τ; q is renormalised after
each update against rounding.

Also here: `rotation_errors`, the compiled residual of the quaternion fit.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.linalg import expm

#: Largest RKMK substep of the orientation integrator, as a fraction of τ.
MAX_SUBSTEP = 1e-3


@lru_cache(maxsize=64)
def linear_step(alpha_z: float, beta_z: float, tau: float, h: float) -> tuple[NDArray, ...]:
    """Exact one-step map of the error system over a step h [s] with first-order-hold forcing.

    The state is x = (y − g, z). Returns ``(Φ (2, 2), Γ0 (2,), Γ1 (2,))`` so that
    ``x[k+1] = Φ x[k] + Γ0 f[k] + Γ1 f[k+1]`` holds exactly when f is linear on the step.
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
    """Roll out the linear transformation system, starting at rest, at times (N,) [s].

    starts, goals (B, n); forcing (N, n) = f at the samples. Returns positions (B, N, n) and
    velocities (B, N, n) [units/s]. Steps that differ by less than 1 ps share one map.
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

    maps (M, 2, 4): ``[Φ | Γ0 | Γ1]`` of `linear_step` for each distinct step length, and
    which (N − 1,) the map of each step; tau [s]; starts, goals (B, n); forcing (N, n) = f
    at the samples. Writes positions (B, N, n) and velocities (B, N, n) = z / τ.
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
def _multiply(a0, a1, a2, a3, b0, b1, b2, b3):
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@njit(cache=True, inline="always")
def _rotation_vector_to_goal(g, q0, q1, q2, q3, shortest):
    """2 log(g ∗ q̄) for the quaternion q = (q0, q1, q2, q3).

    shortest: the sign-aware rotation (angle ≤ π); otherwise the signs of g and q decide,
    as in Ude et al., and the angle reaches 2π, so that a movement demonstrated through more
    than half a turn keeps its way round.
    """
    r0, r1, r2, r3 = _multiply(g[0], g[1], g[2], g[3], q0, -q1, -q2, -q3)
    if shortest and r0 < 0.0:
        r0, r1, r2, r3 = -r0, -r1, -r2, -r3
    norm_v = math.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
    if norm_v < 1e-12 and r0 > 0.0:
        scale = 2.0 / r0
    elif norm_v == 0.0:
        scale = 0.0
    else:
        scale = 2.0 * math.atan2(norm_v, r0) / norm_v
    return r1 * scale, r2 * scale, r3 * scale


@njit(cache=True, inline="always")
def _rotate_by(w0, w1, w2, step, q0, q1, q2, q3):
    """exp(step/2 · ω) ∗ q: q turned by the rotation vector step · ω (ω = w0, w1, w2)."""
    v0 = 0.5 * step * w0
    v1 = 0.5 * step * w1
    v2 = 0.5 * step * w2
    angle = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    sinc = 1.0 - angle * angle / 6.0 if angle < 1e-8 else math.sin(angle) / angle
    p0, p1, p2, p3 = _multiply(math.cos(angle), sinc * v0, sinc * v1, sinc * v2, q0, q1, q2, q3)
    norm = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3)
    return p0 / norm, p1 / norm, p2 / norm, p3 / norm


@njit(cache=True, inline="always")
def _eta_rate(forcing, k, fraction, g, gains, q, eta):
    """η̇ = (α_z (β_z 2 log(g ∗ q̄) − η) + f) / τ for gains = (τ, α_z, β_z), q and η tuples,
    with f linear between samples k and k + 1 and taken `fraction` of the way."""
    tau, alpha_z, beta_z = gains
    e0, e1, e2 = _rotation_vector_to_goal(g, q[0], q[1], q[2], q[3], False)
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

    times (N,) [s]; start, goal (B, 4) unit quaternions (w, x, y, z); forcing (N, 3) = f at
    the samples, linear in between; n_substeps per sample interval. Writes quaternions
    (B, N, 4) and etas (B, N, 3) = τ ω, ω the angular velocity in the base frame [rad/s].
    The movement starts at rest.
    """
    n_batch = start.shape[0]
    n_samples = times.shape[0]
    gains = (tau, alpha_z, beta_z)
    for b in range(n_batch):
        g = goal[b]
        q0, q1, q2, q3 = start[b, 0], start[b, 1], start[b, 2], start[b, 3]
        n0 = n1 = n2 = 0.0
        quaternions[b, 0, 0] = q0
        quaternions[b, 0, 1] = q1
        quaternions[b, 0, 2] = q2
        quaternions[b, 0, 3] = q3
        etas[b, 0, 0] = etas[b, 0, 1] = etas[b, 0, 2] = 0.0
        for k in range(n_samples - 1):
            h = (times[k + 1] - times[k]) / n_substeps
            for j in range(n_substeps):
                # Stage 1 at the start of the substep, stage 2 at its midpoint.
                q, eta = (q0, q1, q2, q3), (n0, n1, n2)
                d0, d1, d2 = _eta_rate(forcing, k, j / n_substeps, g, gains, q, eta)
                m0, m1, m2, m3 = _rotate_by(n0 / tau, n1 / tau, n2 / tau, 0.5 * h, q0, q1, q2, q3)
                h0, h1, h2 = n0 + 0.5 * h * d0, n1 + 0.5 * h * d1, n2 + 0.5 * h * d2
                mid_q, mid_eta = (m0, m1, m2, m3), (h0, h1, h2)
                d0, d1, d2 = _eta_rate(forcing, k, (j + 0.5) / n_substeps, g, gains, mid_q, mid_eta)
                q0, q1, q2, q3 = _rotate_by(h0 / tau, h1 / tau, h2 / tau, h, q0, q1, q2, q3)
                n0, n1, n2 = n0 + h * d0, n1 + h * d1, n2 + h * d2
            quaternions[b, k + 1, 0] = q0
            quaternions[b, k + 1, 1] = q1
            quaternions[b, k + 1, 2] = q2
            quaternions[b, k + 1, 3] = q3
            etas[b, k + 1, 0] = n0
            etas[b, k + 1, 1] = n1
            etas[b, k + 1, 2] = n2


@njit(cache=True)
def rotation_errors(targets, quaternions):
    """2 log(t ∗ q̄) (N, 3): the shortest rotation vectors [rad] (base frame) that turn unit
    quaternions (N, 4) onto targets (N, 4)."""
    out = np.empty((targets.shape[0], 3))
    for k in range(targets.shape[0]):
        q = quaternions[k]
        out[k, 0], out[k, 1], out[k, 2] = _rotation_vector_to_goal(
            targets[k], q[0], q[1], q[2], q[3], True
        )
    return out

"""The compiled integrators against independent references."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from hrca.dmp.integrators import (
    integrate_quaternion,
    linear_rollout,
    linear_step,
    rotation_errors,
)
from hrca.geometry import quat_angle, quat_conjugate, quat_exp, quat_log, quat_multiply


def test_linear_step_is_exact_for_a_ramp_of_forcing():
    tau, a, b, h = 2.0, 25.0, 6.25, 0.01
    phi, g0, g1 = linear_step(a, b, tau, h)
    f0, f1, x0 = 3.0, -2.0, np.array([0.1, -0.4])

    def rhs(t, x):
        f = f0 + (f1 - f0) * t / h
        return [x[1] / tau, (-a * b * x[0] - a * x[1] + f) / tau]

    reference = solve_ivp(rhs, (0, h), x0, rtol=1e-12, atol=1e-14).y[:, -1]
    assert_allclose(phi @ x0 + g0 * f0 + g1 * f1, reference, rtol=0, atol=1e-12)


def test_linear_rollout_matches_an_ode_solver_with_smooth_forcing():
    tau, a, b = 1.5, 25.0, 6.25
    times = np.linspace(0.0, 2.0, 2001)
    forcing = np.sin(3 * times)[:, None] * [1.0, -2.0]
    positions, velocities = linear_rollout(
        times, tau, a, b, np.array([[0.3, -0.1]]), np.array([[1.0, 0.5]]), forcing
    )

    def rhs(t, x):
        f = np.sin(3 * t) * np.array([1.0, -2.0])
        e, z = x[:2], x[2:]
        return np.r_[z / tau, (-a * b * e - a * z + f) / tau]

    reference = solve_ivp(rhs, (0, 2.0), [-0.7, -0.6, 0, 0], t_eval=times, rtol=1e-11, atol=1e-13).y
    assert np.abs(positions[0] - (np.array([1.0, 0.5]) + reference[:2].T)).max() <= 1e-7
    assert np.abs(velocities[0] - reference[2:].T / tau).max() <= 1e-6


def ramp(t):
    """A forcing term (..., 3) linear in time: first-order hold reproduces it exactly."""
    t = np.asarray(t)[..., None]
    return np.array([5.0, -3.0, 1.0]) + t * np.array([-4.0, 6.0, 2.0])


def quaternion_rollout(n_samples, n_substeps=1):
    times = np.linspace(0.0, 2.0, n_samples)
    forcing = ramp(times)
    start = quat_exp([[0.3, -0.2, 0.1]])
    goal = quat_exp([[-0.5, 0.4, 0.2]])
    quaternions = np.empty((1, n_samples, 4))
    etas = np.empty((1, n_samples, 3))
    integrate_quaternion(
        times, 2.0, 25.0, 6.25, n_substeps, start, goal, forcing, quaternions, etas
    )
    return quaternions[0], etas[0]


def test_quaternion_integrator_is_second_order_and_stays_unit():
    fine, _ = quaternion_rollout(8001)
    errors = []
    for n in (251, 501, 1001):
        q, _ = quaternion_rollout(n)
        errors.append(quat_angle(q[-1], fine[-1]))
        assert np.abs(np.linalg.norm(q, axis=1) - 1).max() <= 1e-12
    assert 3.0 <= errors[0] / errors[1] <= 5.0
    assert 3.0 <= errors[1] / errors[2] <= 5.0


def test_substeps_refine_the_same_grid():
    coarse, _ = quaternion_rollout(201, n_substeps=1)
    refined, _ = quaternion_rollout(201, n_substeps=8)
    fine, _ = quaternion_rollout(8001)
    assert quat_angle(refined[-1], fine[-1]) < quat_angle(coarse[-1], fine[-1]) / 40


def test_quaternion_integrator_matches_an_ode_solver():
    """Reference: the same ODE in the embedding R⁴ with a tight tolerance, renormalised."""
    times = np.linspace(0.0, 2.0, 2001)
    q, eta = quaternion_rollout(2001, n_substeps=8)
    goal = quat_exp([-0.5, 0.4, 0.2])

    def rhs(t, x):
        quat, n = x[:4] / np.linalg.norm(x[:4]), x[4:]
        f = ramp(t)
        error = 2 * quat_log(quat_multiply(goal, quat * [1, -1, -1, -1]))
        q_dot = 0.5 * quat_multiply(np.r_[0.0, n / 2.0], quat)
        return np.r_[q_dot, (25.0 * (6.25 * error - n) + f) / 2.0]

    x0 = np.r_[quat_exp([0.3, -0.2, 0.1]), 0, 0, 0]
    ref = solve_ivp(rhs, (0, 2.0), x0, t_eval=times, rtol=1e-11, atol=1e-12).y.T
    ref_q = ref[:, :4] / np.linalg.norm(ref[:, :4], axis=1, keepdims=True)
    assert quat_angle(q, ref_q).max() <= 2e-7
    assert np.abs(eta - ref[:, 4:]).max() <= 5e-6


def test_linear_rollout_handles_uneven_steps():
    tau, a, b = 1.0, 25.0, 6.25
    times = np.sort(np.r_[0.0, np.random.default_rng(0).uniform(0, 1, 400), 1.0])
    forcing = np.zeros((times.size, 1))
    positions, _ = linear_rollout(times, tau, a, b, np.array([[1.0]]), np.array([[0.0]]), forcing)
    # Critically damped from rest: e(t) = (1 + ω t) exp(−ω t), ω = α_z / (2 τ).
    omega = a / (2 * tau)
    exact = (1 + omega * times) * np.exp(-omega * times)
    assert np.abs(positions[0, :, 0] - exact).max() <= 1e-10


def test_rotation_errors_are_the_shortest_rotation_vectors(rng):
    """2 log(t ∗ q̄) by the compiled residual against the numpy functions, with the signs of
    targets and quaternions flipped at random (sign-aware), to 1e-15 rad (an ulp of π)."""
    targets = quat_exp(rng.normal(0, 1.0, (200, 3)))
    quaternions = quat_exp(rng.normal(0, 1.0, (200, 3)))
    flipped = quaternions * rng.choice([-1.0, 1.0], (200, 1))
    expected = 2.0 * quat_log(quat_multiply(targets, quat_conjugate(quaternions)))
    assert_allclose(rotation_errors(targets, flipped), expected, rtol=0, atol=1e-15)
    assert np.linalg.norm(expected, axis=1).max() > np.pi / 2  # beyond a quarter turn too


def test_the_integrator_keeps_its_way_round_past_half_a_turn():
    """Not sign-aware towards the goal: from 200° away (the start's sign chosen so the goal
    is reached the long way round) the rollout turns through 200°, not the short 160°."""
    axis = np.array([0.0, 0.0, 1.0])
    start = quat_exp([0.5 * np.radians(200.0) * axis])
    goal = np.array([[1.0, 0.0, 0.0, 0.0]])
    times = np.linspace(0.0, 3.0, 3001)
    quaternions = np.empty((1, times.size, 4))
    etas = np.empty((1, times.size, 3))
    integrate_quaternion(
        times, 1.0, 25.0, 6.25, 1, start, goal, np.zeros((times.size, 3)), quaternions, etas
    )
    turned = np.degrees(np.sum(etas[0, 1:, 2] * np.diff(times)))  # ∫ ω_z dt, τ = 1
    assert turned == pytest.approx(-200.0, abs=0.5)
    assert quat_angle(quaternions[0, -1], goal[0]) < 1e-3

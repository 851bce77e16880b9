"""Benchmark hrca's 6-DoF PoseDMP against movement_primitives' CartesianDMP.

Both libraries learn the same seeded 6-DoF demonstration (4 s, 2000 samples at 2 ms,
50 basis functions per dimension) in one process and are compared on fit time, rollout
time, batch rollouts to many goals, reproduction error and goal error for a moved goal.

Run:  python benchmarks/dmp_vs_peers.py [--quick]
Needs the ``bench`` extra: ``pip install -e '.[bench]'`` (movement-primitives, pytransform3d).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from hrca.dmp import PoseDMP
from hrca.dmp.resampling import resample, resample_quaternions
from hrca.geometry import Pose, quat_angle, quat_exp, quat_multiply

DT = 0.002  # demonstration / output step [s]
N_SAMPLES = 2000  # 2000 samples at 2 ms: t = 0 ... 3.998 s
N_BASIS = 50  # basis functions per dimension
SEED = 7
OVERSHOOT = 1.25  # goal error is also read at t = 1.25 T
NEW_GOAL_SHIFT = np.array([0.04, -0.03, 0.02])  # [m], |shift| ~ 5.4 cm
NEW_GOAL_ROTVEC = np.deg2rad(15.0) * np.array([0.0, 0.6, 0.8])  # 15 deg, world frame

Array = np.ndarray


def orientation_error_deg(q1: Array, q2: Array) -> Array:
    """Sign-aware angle between unit quaternions (..., 4), in degrees."""
    return np.rad2deg(quat_angle(q1, q2))


# ------------------------------------------------------------------------ demonstration


def min_jerk(tau: Array) -> Array:
    """Minimum-jerk profile 10τ³ - 15τ⁴ + 6τ⁵ (0 → 1, rest at both ends)."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def make_demo(seed: int = SEED, n_samples: int = N_SAMPLES, dt: float = DT):
    """Seeded smooth 6-DoF demonstration: times (N,), positions (N,3) m, quaternions (N,4).

    Position: a minimum-jerk point-to-point move (~24 cm) plus sines under a
    (4τ(1-τ))³ envelope (a few cm). Orientation: a rotation-vector path (~45 deg,
    minimum-jerk, plus ~8 deg of enveloped wiggle) applied to a fixed start
    orientation. Velocity and acceleration vanish at both ends.
    """
    rng = np.random.default_rng(seed)
    times = np.arange(n_samples) * dt
    tau = times / times[-1]
    s = min_jerk(tau)[:, None]
    env = ((4.0 * tau * (1.0 - tau)) ** 3)[:, None]

    def wiggle(amplitude: float) -> Array:
        out = np.zeros((n_samples, 3))
        for k in (1, 2, 3):
            amp = amplitude * rng.uniform(0.5, 1.0, 3) / k
            phi = rng.uniform(0.0, 2.0 * np.pi, 3)
            out += amp * np.sin(2.0 * np.pi * k * tau[:, None] + phi)
        return env * out

    p0 = np.array([0.45, -0.10, 0.30])
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    positions = p0 + 0.24 * direction * s + wiggle(0.04)

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rotvec = np.deg2rad(45.0) * axis * s + wiggle(np.deg2rad(8.0))
    q0 = quat_exp(0.5 * np.array([2.8, 0.4, -0.3]))  # a tool-down-ish start
    quaternions = quat_multiply(quat_exp(0.5 * rotvec), q0)
    return times, positions, quaternions


def moved_goal(position: Array, quaternion: Array) -> Array:
    """The demo goal shifted by NEW_GOAL_SHIFT and rotated by NEW_GOAL_ROTVEC, as (7,)."""
    q = quat_multiply(quat_exp(0.5 * NEW_GOAL_ROTVEC), quaternion)
    return np.concatenate([position + NEW_GOAL_SHIFT, q])


def random_goals(position: Array, quaternion: Array, n: int, seed: int = SEED) -> Array:
    """``n`` goals (n, 7) within ±5 cm and up to 20 deg of the demo goal."""
    rng = np.random.default_rng(seed + 1)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rot = axes * np.deg2rad(rng.uniform(0.0, 20.0, (n, 1)))
    quats = quat_multiply(quat_exp(0.5 * rot), np.broadcast_to(quaternion, (n, 4)))
    return np.hstack([position + rng.uniform(-0.05, 0.05, (n, 3)), quats])


# ---------------------------------------------------------------------------- adapters


@dataclass
class Rollout:
    """One trajectory: times (N,), positions (N,3), quaternions (N,4)."""

    times: Array
    positions: Array
    quaternions: Array


class PeerAdapter:
    """movement_primitives.dmp.CartesianDMP with its defaults (except dt and n_weights).

    Defaults in 0.9.1: alpha_y=25, beta_y=6.25, int_dt=1 ms, smooth_scaling=False. The
    position part is integrated by its Cython RK4 with one step per output step dt (int_dt
    is not used there); the quaternion part by semi-implicit Euler sub-steps of int_dt. The
    forcing term (normalised Gaussians of the phase z = exp(-ln(100) t / T), times z) is
    evaluated in Python once per (sub-)step, which dominates its rollout time. Its RK4
    evaluates the forcing term at [t, t + dt/2, t + dt] with t the *end* of the step, i.e.
    one step ahead; that lead, not the fit, causes most of its position reproduction error.

    ``open_loop(run_t=...)`` integrates past execution_time (output grid
    ``np.arange(0, run_t + dt, dt)``, which may end up to dt after run_t): the phase keeps
    decaying and the forcing term is not switched off, so the end state drifts off the goal
    after T. The 1.25 T figures come from one such run with run_t = 1.25 T.
    """

    name = "movement_primitives"

    def __init__(self) -> None:
        from movement_primitives.dmp import CartesianDMP

        self._cls = CartesianDMP
        self.version = importlib.metadata.version("movement-primitives")

    def fit(self, times: Array, positions: Array, quaternions: Array) -> Any:
        dmp = self._cls(
            execution_time=float(times[-1] - times[0]), dt=DT, n_weights_per_dim=N_BASIS
        )
        demo = np.hstack([positions, quaternions])
        dmp.imitate(times, demo)  # also configures start_y = demo[0], goal_y = demo[-1]
        return dmp

    def rollout(self, model: Any, goal: Array | None = None, until: float | None = None):
        demo_goal = np.copy(model.goal_y)
        if goal is not None:
            model.configure(goal_y=np.asarray(goal, dtype=float))
        try:
            t, y = model.open_loop(run_t=until)
        finally:
            model.configure(goal_y=demo_goal)
        return Rollout(t, y[:, :3], y[:, 3:])

    def rollout_many(self, model: Any, starts: Array, goals: Array) -> tuple[Array, Array]:
        # No batch API: configure + open_loop per goal.
        demo_start, demo_goal = np.copy(model.start_y), np.copy(model.goal_y)
        pos, quat = [], []
        for start, goal in zip(starts, goals, strict=True):
            model.configure(start_y=start, goal_y=goal)
            _, y = model.open_loop()
            pos.append(y[:, :3])
            quat.append(y[:, 3:])
        model.configure(start_y=demo_start, goal_y=demo_goal)
        return np.stack(pos), np.stack(quat)


class HrcaAdapter:
    """hrca.dmp.PoseDMP; batch rollouts use its vectorised ``rollout_batch``."""

    name = "hrca"

    def __init__(self) -> None:
        self.version = importlib.metadata.version("hrca")

    def fit(self, times: Array, positions: Array, quaternions: Array) -> Any:
        return PoseDMP.fit(times, positions, quaternions, n_basis=N_BASIS)

    def rollout(self, model: Any, goal: Array | None = None, until: float | None = None):
        pose = None if goal is None else Pose(position=goal[:3], quaternion=goal[3:])
        traj = model.rollout(goal=pose, dt=DT, until=until)
        return Rollout(
            np.asarray(traj.times), np.asarray(traj.positions), np.asarray(traj.quaternions)
        )

    def rollout_many(self, model: Any, starts: Array, goals: Array) -> tuple[Array, Array]:
        batch = model.rollout_batch(starts, goals, dt=DT)
        return np.asarray(batch.positions), np.asarray(batch.quaternions)


# --------------------------------------------------------------------------- measuring


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall time [s] of ``repeats`` calls of ``fn`` and the last result."""
    samples, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples), result


def value_at(traj: Rollout, t: float) -> tuple[Array, Array]:
    """Position and quaternion of the sample nearest to time ``t``."""
    i = int(np.argmin(np.abs(traj.times - t)))
    return traj.positions[i], traj.quaternions[i]


def benchmark(lib: Any, demo: tuple[Array, Array, Array], n_goals: int, repeats: int) -> dict:
    """Run every measurement for one library adapter; returns a metric dict."""
    times, positions, quaternions = demo
    T = float(times[-1] - times[0])
    fit = lib.fit
    res: dict[str, Any] = {}
    model = fit(times, positions, quaternions)  # warm-up (and hrca JIT)
    t0 = time.perf_counter()
    lib.rollout(model)
    res["cold_rollout_s"] = time.perf_counter() - t0
    res["fit_s"], model = median_time(lambda: fit(times, positions, quaternions), repeats)
    res["rollout_s"], rep = median_time(lambda: lib.rollout(model), repeats)

    goals = random_goals(positions[-1], quaternions[-1], n_goals)
    starts = np.tile(np.concatenate([positions[0], quaternions[0]]), (n_goals, 1))
    lib.rollout_many(model, starts[:2], goals[:2])  # warm-up of the batch path
    batch_repeats = 1 if isinstance(lib, PeerAdapter) else max(1, repeats // 2)
    res["batch_s"], (bpos, bquat) = median_time(
        lambda: lib.rollout_many(model, starts, goals), batch_repeats
    )
    res["batch_repeats"] = batch_repeats

    pos_r = resample(rep.times, rep.positions, times)
    quat_r = resample_quaternions(rep.times, rep.quaternions, times)
    res["rep_pos_mm"] = 1e3 * float(np.sqrt(np.mean(np.sum((pos_r - positions) ** 2, axis=1))))
    res["rep_rot_deg"] = float(np.sqrt(np.mean(orientation_error_deg(quat_r, quaternions) ** 2)))

    goal = moved_goal(positions[-1], quaternions[-1])
    traj = lib.rollout(model, goal=goal, until=OVERSHOOT * T)
    for key, t in (("T", T), ("1.25T", OVERSHOOT * T)):
        p, q = value_at(traj, t)
        res[f"goal_pos_mm@{key}"] = 1e3 * float(np.linalg.norm(p - goal[:3]))
        res[f"goal_rot_deg@{key}"] = float(orientation_error_deg(q, goal[3:]))
    p_T, _ = value_at(traj, T)
    res["drift_mm"] = 1e3 * float(np.linalg.norm(traj.positions[-1] - p_T))
    res["t_end"] = float(traj.times[-1])

    # Cross-checks on the batch output: member 0 against a single rollout to goal 0,
    # and the median final-sample goal error over all members.
    single = lib.rollout(model, goal=goals[0])
    n = min(len(single.times), bpos.shape[1])
    res["batch_dev_mm"] = 1e3 * float(np.max(np.abs(bpos[0, :n] - single.positions[:n])))
    res["batch_dev_deg"] = float(
        np.max(orientation_error_deg(bquat[0, :n], single.quaternions[:n]))
    )
    res["batch_goal_mm"] = 1e3 * float(
        np.median(np.linalg.norm(bpos[:, -1] - goals[:, :3], axis=1))
    )
    res["batch_goal_deg"] = float(np.median(orientation_error_deg(bquat[:, -1], goals[:, 3:])))
    res["batch_shape"] = bpos.shape
    return res


# ---------------------------------------------------------------------------- reporting


def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (or platform.processor())."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_line(peer_version: str, hrca_version: str) -> str:
    """One line describing the machine and the library versions."""
    cores = os.cpu_count()
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = cores
    parts = [
        f"CPU: {cpu_model()}",
        f"{cores} cores ({usable} usable)",
        f"Python {platform.python_version()}",
        f"numpy {np.__version__}",
        f"movement-primitives {peer_version}",
        f"pytransform3d {importlib.metadata.version('pytransform3d')}",
        f"hrca {hrca_version}",
        f"Python loop {python_loop_ns():.0f} ns/iter",
    ]
    return " · ".join(parts)


def python_loop_ns() -> float:
    """Calibration: ns per iteration of a plain Python ``for`` loop (best of 3)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        acc = 0
        for i in range(1_000_000):
            acc += i
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def _fmt(value: float | None, digits: int) -> str:
    if value is None:
        return "n/a"
    if value != 0.0 and abs(value) < 10.0**-digits:
        return f"{value:.1e}"
    return f"{value:.{digits}f}"


def _ratio(peer: float | None, ours: float | None) -> str:
    if peer is None or ours is None:
        return "n/a"
    if ours <= 0.0:
        return "∞" if peer > 0.0 else "1.0×"
    return f"{peer / ours:.3g}×"


def build_table(hrca: dict, peer: dict, n_goals: int, repeats: int) -> Table:
    """Rich table: one row per metric, one column per library, plus peer ÷ hrca."""
    table = Table(title="6-DoF DMP: hrca vs movement_primitives", title_justify="left")
    table.add_column("metric")
    table.add_column("hrca", justify="right")
    table.add_column("movement_primitives", justify="right")
    table.add_column("speed-up / ratio\n(peer ÷ hrca)", justify="right")
    rows = [
        (f"fit, median of {repeats} [ms]", "fit_s", 1e3, 1),
        (f"one rollout, median of {repeats} [ms]", "rollout_s", 1e3, 2),
        (f"{n_goals} rollouts to {n_goals} goals [s]", "batch_s", 1.0, 3),
        ("reproduction: position RMSE [mm]", "rep_pos_mm", 1.0, 3),
        ("reproduction: orientation RMSE [deg]", "rep_rot_deg", 1.0, 4),
        ("new goal: position error at T [mm]", "goal_pos_mm@T", 1.0, 2),
        ("new goal: orientation error at T [deg]", "goal_rot_deg@T", 1.0, 3),
        ("new goal: position error at 1.25 T [mm]", "goal_pos_mm@1.25T", 1.0, 2),
        ("new goal: orientation error at 1.25 T [deg]", "goal_rot_deg@1.25T", 1.0, 3),
        ("new goal: position drift T → 1.25 T [mm]", "drift_mm", 1.0, 2),
    ]
    for label, key, scale, digits in rows:
        ours = hrca[key] * scale
        theirs = peer[key] * scale
        table.add_row(escape(label), _fmt(ours, digits), _fmt(theirs, digits), _ratio(theirs, ours))
    return table


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="smoke test: 3 repeats and 10 goals instead of 7/100"
    )
    parser.add_argument("--seed", type=int, default=SEED, help="demonstration seed")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table; returns the exit code."""
    args = parse_args(argv)
    repeats, n_goals = (3, 10) if args.quick else (7, 100)
    console = Console()
    if not console.is_terminal:
        console = Console(width=120)

    try:
        peer_lib = PeerAdapter()
    except ImportError as exc:
        console.print(
            f"[red]movement_primitives is not installed ({escape(str(exc))}); "
            "pip install -e '.\\[bench]'"
        )
        return 2
    hrca_lib = HrcaAdapter()
    console.print(escape(machine_line(peer_lib.version, hrca_lib.version)), highlight=False)
    demo = make_demo(args.seed)
    times, positions, quaternions = demo
    rot = orientation_error_deg(quaternions[0], quaternions).max()
    console.print(
        f"demo: {len(times)} samples, dt {DT * 1e3:g} ms, T = {times[-1]:.3f} s, "
        f"{N_BASIS} basis functions/dim; position excursion "
        f"{1e2 * np.ptp(positions, axis=0).max():.1f} cm (max axis), "
        f"start→goal {1e2 * np.linalg.norm(positions[-1] - positions[0]):.1f} cm, "
        f"max rotation from start {rot:.1f} deg; seed {args.seed}"
    )
    console.print(
        "Each library gets one untimed warm-up call of fit, rollout and the batch path "
        "before timing (hrca JIT-compiles its integrators with numba on first use)."
    )

    hrca_res = benchmark(hrca_lib, demo, n_goals, repeats)
    peer_res = benchmark(peer_lib, demo, n_goals, repeats)

    console.print(build_table(hrca_res, peer_res, n_goals, repeats))
    goal = moved_goal(positions[-1], quaternions[-1])
    console.print(
        f"new goal: demo goal moved by {1e2 * np.linalg.norm(NEW_GOAL_SHIFT):.1f} cm and "
        f"rotated by {orientation_error_deg(goal[3:], quaternions[-1]):.1f} deg; "
        f"{n_goals} goals: uniform ±5 cm, random axis, 0-20 deg. Orientation errors are "
        "sign-aware rotation angles (hrca.geometry.quat_angle)."
    )
    console.print(
        f"batch: hrca = one rollout_batch call (median of {hrca_res['batch_repeats']}); "
        "peer = configure + open_loop per goal (1 run)."
    )
    for name, res in (("hrca", hrca_res), ("peer", peer_res)):
        console.print(
            f"{name}: cold first rollout {1e3 * res['cold_rollout_s']:.1f} ms; "
            f"batch output {res['batch_shape']}; batch member 0 vs single rollout "
            f"max dev {res['batch_dev_mm']:.2g} mm / {res['batch_dev_deg']:.2g} deg; "
            f"median final goal error over the batch {res['batch_goal_mm']:.2f} mm / "
            f"{res['batch_goal_deg']:.3f} deg; 1.25 T run ends at t = {res['t_end']:.3f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

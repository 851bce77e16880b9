"""The DMP demo: learn one synthetic 6-DoF demonstration, send it to new goals, plot it.

It shows the DMP library on its own: the learned motion reproducing the demonstration,
reaching goals moved by a few centimetres and turned by up to 30°, holding them, and keeping
the demonstrated shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrca.dmp import PoseDMP, PoseTrajectory
from hrca.dmp.synthetic import SyntheticDemonstration, synthetic_demonstration
from hrca.geometry import Pose, quat_angle, quat_exp, quat_multiply
from hrca.randomness import Stream, stream


@dataclass(frozen=True)
class GoalResult:
    """One generalisation: the goal's offset from the demonstrated one, and the errors.

    Parameters
    ----------
    offset_mm, turn_deg : float
        The goal's distance [mm] and turn [deg] from the demonstrated one.
    error_at_end_mm, error_at_end_deg : float
        Distance [mm] and angle [deg] from the goal at τ.
    error_held_mm, error_held_deg : float
        Distance [mm] and angle [deg] from the goal at 1.25 τ.
    """

    offset_mm: float
    turn_deg: float
    error_at_end_mm: float
    error_at_end_deg: float
    error_held_mm: float
    error_held_deg: float


@dataclass(frozen=True)
class DemoReport:
    """What the demo did: reproduction error, per-goal results, files written.

    Parameters
    ----------
    reproduction_mm, reproduction_deg : float
        RMS error of the reproduction against the demonstration [mm], [deg].
    goals : list of GoalResult
        One per new goal.
    skill_path, plot_path : pathlib.Path
        The skill JSON and the PNG plot written.
    """

    reproduction_mm: float
    reproduction_deg: float
    goals: list[GoalResult]
    skill_path: Path
    plot_path: Path


def random_goals(
    demo: SyntheticDemonstration, rng: np.random.Generator, n_goals: int
) -> list[Pose]:
    """`n_goals` goals moved by 2–8 cm and turned by 5–30° from the demonstrated one."""
    goals = []
    for _ in range(n_goals):
        direction = rng.normal(size=3)
        axis = rng.normal(size=3)
        position = demo.positions[-1] + rng.uniform(0.02, 0.08) * direction / np.linalg.norm(
            direction
        )
        turn = np.radians(rng.uniform(5.0, 30.0)) * axis / np.linalg.norm(axis)
        goals.append(Pose(position, quat_multiply(quat_exp(0.5 * turn), demo.quaternions[-1])))
    return goals


def run_dmp_demo(seed: int, out_dir: Path, n_goals: int = 5) -> DemoReport:
    """Fit, generalise to `n_goals` random goals, write the skill JSON and a PNG plot.

    The demonstration and the goals come from their own streams of `seed`; the files go into
    `out_dir` (made if missing).
    """
    demo = synthetic_demonstration(stream(seed, Stream.DEMONSTRATION))
    dmp = PoseDMP.fit(demo.times, demo.positions, demo.quaternions, n_basis=50)
    reproduction = dmp.rollout()
    goals = random_goals(demo, stream(seed, Stream.GOALS), n_goals)
    batch = dmp.rollout_batch(None, goals, until=1.25 * dmp.tau)
    end = int(np.searchsorted(batch.times, dmp.tau))
    results = []
    for i, goal in enumerate(goals):
        offset, turn = goal.distance(dmp.goal)
        at_end = Pose(batch.positions[i, end], batch.quaternions[i, end]).distance(goal)
        held = Pose(batch.positions[i, -1], batch.quaternions[i, -1]).distance(goal)
        results.append(
            GoalResult(
                1e3 * offset,
                float(np.degrees(turn)),
                1e3 * at_end[0],
                float(np.degrees(at_end[1])),
                1e3 * held[0],
                float(np.degrees(held[1])),
            )
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    skill_path = out_dir / "dmp_demo_skill.json"
    dmp.save(skill_path)
    plot_path = out_dir / "dmp_demo.png"
    plot_demo(demo, reproduction, batch, goals, plot_path)
    return DemoReport(
        1e3 * float(np.sqrt(np.mean(np.sum((reproduction.positions - demo.positions) ** 2, 1)))),
        float(
            np.degrees(
                np.sqrt(np.mean(quat_angle(reproduction.quaternions, demo.quaternions) ** 2))
            )
        ),
        results,
        skill_path,
        plot_path,
    )


def plot_demo(
    demo: SyntheticDemonstration,
    reproduction: PoseTrajectory,
    batch: PoseTrajectory,
    goals: list[Pose],
    path: Path,
) -> None:
    """Paths in 3-D with tool axes, and each rotation's angle to its goal over time."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    from hrca.geometry import quat_rotate

    figure = plt.figure(figsize=(13, 5.5))
    space = figure.add_subplot(1, 2, 1, projection="3d")
    space.plot(*demo.positions.T, color="black", linewidth=3, label="demonstration")
    space.plot(*reproduction.positions.T, color="tab:orange", linestyle="--", label="reproduction")
    colours = plt.cm.viridis(np.linspace(0.1, 0.9, len(goals)))
    for i, (goal, colour) in enumerate(zip(goals, colours, strict=True)):
        space.plot(*batch.positions[i].T, color=colour, label=f"new goal {i + 1}")
        space.scatter(*goal.position, color=colour, marker="x", s=60)
        for k in np.linspace(0, batch.times.size - 1, 8).astype(int):
            axis = quat_rotate(batch.quaternions[i, k], [0.0, 0.0, 0.03])
            space.quiver(*batch.positions[i, k], *axis, color=colour, linewidth=0.8)
    extent = np.concatenate((demo.positions, batch.positions.reshape(-1, 3)))
    space.set_box_aspect(np.ptp(extent, axis=0))
    space.set_xlabel("x [m]")
    space.set_ylabel("y [m]")
    space.set_zlabel("z [m]")
    space.set_title("Tool paths (arrows: tool z axis)")
    space.legend(loc="upper left", fontsize=8)
    angles = figure.add_subplot(1, 2, 2)
    for i, (goal, colour) in enumerate(zip(goals, colours, strict=True)):
        angle = np.degrees(quat_angle(batch.quaternions[i], goal.quaternion))
        angles.plot(batch.times, angle, color=colour, label=f"goal {i + 1}")
    angles.axvline(demo.times[-1], color="grey", linestyle=":", label="end of demonstration τ")
    angles.set_xlabel("time [s]")
    angles.set_ylabel("angle to goal orientation [deg]")
    angles.set_title("Orientation converges and is held")
    angles.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)

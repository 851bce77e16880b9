"""The paper's teaching experiment (Tables I and II) in the twin: the simulated worker
teaches the insertion with the admittance KTC and with the robot's native teach mode, and
the demonstrations are compared on time, jerk and the force the hand needed.

Every figure comes from hrca's models (the arm, its drive-train friction, the sensor, the
simulated person), not from a person on a real robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt

from hrca.control.admittance import AdmittanceController, KTCGains, SafetyLimits, Stop
from hrca.control.gravity import estimate_tool_load
from hrca.control.motion import move_to
from hrca.control.native_teach import NATIVE_TEACH, NativeTeachModel
from hrca.control.teaching import run_teaching
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.hardware.interfaces import RobotState, Wrench
from hrca.randomness import Stream, stream
from hrca.sim.backdrive import BackdriveMode
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import SimForceTorqueSensor
from hrca.sim.operator import OperatorParams, SimulatedOperator
from hrca.sim.robot import SimRobot
from hrca.teaching_session import open_demonstration

CONTROLLERS = ("ktc", "native")
#: The one simulated person of both arms of the experiment (`OperatorParams`' defaults).
PERSON = OperatorParams()
#: Tilts of the tool (rotation vectors [rad], base frame) for the tool-load calibration.
CALIBRATION_TILTS = ((0.0, 0.0, 0.0), (0.6, 0.0, 0.0), (0.0, 0.6, 0.0), (-0.5, 0.0, 0.4))


@dataclass(frozen=True)
class DemonstrationRun:
    """One teaching run: times (N,) [s], tool positions (N, 3) [m], the hand's force on the
    tool (N, 3) [N, base frame], whether the bolt ended in the hole, and the stop reason."""

    controller: str
    times: NDArray
    positions: NDArray
    hand_forces: NDArray
    inserted: bool
    stop: str

    @property
    def duration(self) -> float:
        """Demonstration time [s]: from the first motion to the end of the insertion."""
        return float(self.times[-1] - self.times[0])


#: Low-pass cut-off [Hz] applied to the tool trajectory before differentiating it: above
#: voluntary human motion (< 5 Hz), below the servo and sensor noise that triple differences
#: of a 3.5 ms trajectory would otherwise amplify by (1/T)³.
JERK_CUTOFF_HZ = 6.0


def jerk(times: NDArray, positions: NDArray, cutoff_hz: float = JERK_CUTOFF_HZ) -> NDArray:
    """Jerk (N, 3) [m/s³] of a tool trajectory sampled at even times (N,) [s], positions
    (N, 3) [m]: zero-phase 4th-order Butterworth low-pass at `cutoff_hz`, then finite
    differences taken three times (central inside, one-sided at the ends)."""
    period = float(np.median(np.diff(times)))
    derivative = positions
    if 2.0 * cutoff_hz * period < 1.0 and len(times) > 30:
        b, a = butter(4, cutoff_hz, fs=1.0 / period)
        derivative = filtfilt(b, a, positions, axis=0)
    for _ in range(3):
        derivative = np.gradient(derivative, times, axis=0)
    return derivative


def calibrate_tool_load(robot: SimRobot, sensor: SimForceTorqueSensor):
    """Hold the tool still in a few orientations, read the sensor, and estimate its weight
    (`estimate_tool_load`); returns to the start pose."""
    cell = robot.cell
    start = robot.state().tool
    orientations, wrenches = [], []
    for tilt in CALIBRATION_TILTS:
        goal = Pose(start.position, quat_multiply(quat_exp(0.5 * np.array(tilt)), start.quaternion))
        move_to(robot, goal, speed=0.2, settle=60 * robot.period)
        cell.advance(0.05)
        readings = []
        for _ in range(50):
            cell.step()
            readings.append(sensor.read().as_array())
        orientations.append((cell.T_base_sensor()).quaternion)
        wrenches.append(np.mean(readings, axis=0))
    move_to(robot, start, speed=0.2, settle=60 * robot.period)
    load, _ = estimate_tool_load(np.array(orientations), np.array(wrenches))
    return load


def teach(
    controller: str,
    scene_seed: int,
    person_seed: int,
    out: Path | None = None,
    max_duration: float = 60.0,
    person: OperatorParams = PERSON,
    drive_train: NativeTeachModel = NATIVE_TEACH,
) -> DemonstrationRun:
    """One demonstration of the insertion into the scene's target hole by the simulated
    person, with the KTC or in the native teach mode (against `drive_train`); recorded to
    `out` (HDF5) if given.

    The person (`person`, drawn from the person seed's own stream) and the F/T sensor's noise
    (the person seed's sensor stream) are the same whichever controller runs: two calls that
    differ only in `controller` differ only in the controller.
    """
    if controller not in CONTROLLERS:
        raise InvalidInputError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    cell = SimCell.from_seed(scene_seed)
    hole = cell.scene.hole_poses()[cell.scene.target_hole]
    times, positions, forces = [], [], []
    with (
        SimRobot(cell) as robot,
        SimForceTorqueSensor(cell, stream(person_seed, Stream.FT_NOISE)) as sensor,
    ):
        cell.advance(0.1)
        ktc = AdmittanceController(KTCGains(), SafetyLimits(), robot.period, sensor.T_tool_sensor)
        if controller == "ktc":
            ktc.set_load(calibrate_tool_load(robot, sensor))
            ktc.tare(sensor.read().as_array(), robot.state().tool)
        hand = SimulatedOperator(
            cell, robot.state().tool, hole, stream(person_seed, Stream.PERSON), person
        )
        writer = None
        if out is not None:
            writer = open_demonstration(
                out,
                "MELFA RV-5AS-D (MuJoCo twin)",
                sensor,
                ktc if controller == "ktc" else drive_train,
                hole,
            )

        def record(state: RobotState, wrench: Wrench, commanded: Pose, compensated) -> None:
            times.append(state.time)
            positions.append(state.tool.position.copy())
            forces.append(hand.hand_force())
            if writer is not None:
                writer.append(
                    state.time, state.tool, state.joints, wrench.as_array(), compensated, commanded
                )

        try:
            if controller == "ktc":

                def on_cycle(state, wrench, step) -> bool:
                    hand.update()
                    record(state, wrench, step.command, step.wrench)
                    return hand.done

                stop = run_teaching(robot, sensor, ktc, on_cycle, max_duration).stop
            else:
                stop = Stop.NONE
                with BackdriveMode(cell, drive_train):
                    start = cell.time
                    while not hand.done and cell.time - start < max_duration:
                        hand.update()
                        cell.advance(robot.period)
                        state = robot.state()
                        record(state, sensor.read(), state.tool, np.zeros(6))
            hand.release()
        finally:
            if writer is not None:
                writer.event(cell.time, "stop")
                writer.close()
    moving = _first_motion(np.array(positions))
    return DemonstrationRun(
        controller,
        np.array(times)[moving:],
        np.array(positions)[moving:],
        np.array(forces)[moving:],
        hand.done,
        stop.name or "NONE",
    )


def _first_motion(positions: NDArray, threshold: float = 0.001) -> int:
    """Index of the first sample more than `threshold` [m] from the first."""
    moved = np.linalg.norm(positions - positions[0], axis=1) > threshold
    return max(0, int(np.argmax(moved)) - 1) if moved.any() else 0


@dataclass(frozen=True)
class Statistic:
    """Mean, standard deviation and the values of one measure over the demonstrations."""

    mean: float
    std: float
    values: list[float]

    @classmethod
    def of(cls, values: list[float]) -> Statistic:
        array = np.asarray(values, dtype=float)
        return cls(float(array.mean()), float(array.std(ddof=1) if array.size > 1 else 0.0), values)


def measures(run: DemonstrationRun) -> dict[str, float]:
    """Demonstration time [s], jerk norm (RMS of |jerk| [m/s³]), maximum jerk [m/s³] and
    peak hand force [N] of one run."""
    magnitude = np.linalg.norm(jerk(run.times, run.positions), axis=1)
    return {
        "time_s": run.duration,
        "jerk_norm": float(np.sqrt(np.mean(magnitude**2))),
        "max_jerk": float(magnitude.max()),
        "peak_force_n": float(np.linalg.norm(run.hand_forces, axis=1).max()),
    }


def teaching_experiment(
    n_demos: int, out_dir: Path, scene_seed: int = 0, progress=None
) -> dict[str, dict]:
    """Tables I and II: `n_demos` demonstrations with each controller from the same start
    pose into the same hole, by simulated people of different seeds. Writes each
    demonstration (DIR/<controller>_<i>.h5), DIR/results.json, DIR/report.md and
    DIR/ktc_forces.png; returns the results."""
    from hrca.jsonfile import write_json

    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    first_ktc: DemonstrationRun | None = None
    for controller in CONTROLLERS:
        runs = []
        for i in range(n_demos):
            runs.append(teach(controller, scene_seed, 100 + i, out_dir / f"{controller}_{i}.h5"))
            if progress is not None:
                progress(controller, i)
        if controller == "ktc":
            first_ktc = runs[0]
        table = [measures(run) for run in runs]
        results[controller] = {
            key: vars(Statistic.of([row[key] for row in table])) for key in table[0]
        }
        results[controller]["success"] = sum(run.inserted for run in runs)
    write_json(out_dir / "results.json", {"format": "hrca.experiment.ktc", "version": 1, **results})
    (out_dir / "report.md").write_text(report(results, n_demos), encoding="utf-8")
    if first_ktc is not None:
        plot_forces(first_ktc, out_dir / "ktc_forces.png")
    return results


PAPER = {
    "time_s": ("17.17 ± 0.76", "24.66 ± 3.25"),
    "jerk_norm": ("6.71 ± 0.16", "10.55 ± 1.11"),
    "max_jerk": ("—", "—"),
    "peak_force_n": ("≈ 12", "> 50"),
}


def report(results: dict[str, dict], n_demos: int) -> str:
    """The Markdown report of the experiment, beside the paper's figures."""
    lines = [
        "# Teaching experiment: KTC against the native teach mode (Tables I and II)",
        "",
        f"{n_demos} demonstrations with each controller, by simulated people (hrca.sim.operator),",
        "in the MuJoCo twin; every figure comes from hrca's models of the arm, its drive-train",
        "friction (hrca.control.native_teach), the F/T sensor and the person, not from a",
        "person on a real robot. In the native mode the same people hold the gripper body",
        "and push harder (experiments.ktc.NATIVE_PERSON). Jerk: finite differences of the",
        f"tool trajectory taken three times, after a {JERK_CUTOFF_HZ:g} Hz zero-phase low-pass;",
        "jerk norm = RMS of its magnitude [m/s³] (the paper's unit is not stated).",
        "",
        "| measure | KTC (hrca) | native (hrca) | KTC (paper) | native (paper) |",
        "|---|---:|---:|---:|---:|",
    ]
    for key, (ktc_paper, native_paper) in PAPER.items():
        ktc, native = results["ktc"][key], results["native"][key]
        lines.append(
            f"| {key} | {ktc['mean']:.2f} ± {ktc['std']:.2f} | "
            f"{native['mean']:.2f} ± {native['std']:.2f} | {ktc_paper} | {native_paper} |"
        )
    lines.append(
        f"| inserted | {results['ktc']['success']}/{n_demos} | "
        f"{results['native']['success']}/{n_demos} | | |"
    )
    return "\n".join(lines) + "\n"


def plot_forces(run: DemonstrationRun, path: Path) -> None:
    """The hand's force on the tool during a KTC demonstration (like the paper's figure)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 3.5))
    for k, name in enumerate("xyz"):
        axis.plot(run.times - run.times[0], run.hand_forces[:, k], label=f"F{name}")
    axis.plot(run.times - run.times[0], np.linalg.norm(run.hand_forces, axis=1), "k", label="|F|")
    axis.set_xlabel("time [s]")
    axis.set_ylabel("hand force [N]")
    axis.set_title("Hand force during a KTC demonstration (simulated person)")
    axis.legend(ncol=4, fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)

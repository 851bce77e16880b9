"""The paper's teaching experiment (Tables I and II) in the twin: the simulated worker
teaches the insertion with the admittance KTC and with the robot's native teach mode, and
the demonstrations are compared on time, jerk and the force the hand needed.

Every figure comes from hrca's models (the arm, its drive-train friction, the sensor, the
simulated person), not from a person on a real robot.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, filtfilt

from hrca.cell.events import EventBus
from hrca.cell.teaching import open_demonstration
from hrca.cell.twin.devices import twin_devices
from hrca.cell.twin.teaching import TWIN_ROBOT, DemonstrationRun, first_motion, teach_in_twin
from hrca.errors import InvalidInputError
from hrca.jsonfile import write_json
from hrca.randomness import Stream, stream
from hrca.sim.backdrive import BackdriveMode
from hrca.sim.cell import SimCell
from hrca.sim.drive_train import DRIVE_TRAIN, DriveTrain
from hrca.sim.teacher import SimulatedTeacher, TeacherParams

CONTROLLERS = ("ktc", "native")
#: The one simulated person of both arms of the experiment (`TeacherParams`' defaults).
PERSON = TeacherParams()


#: Low-pass cut-off [Hz] applied to the tool trajectory before differentiating it: above
#: voluntary human motion (< 5 Hz), below the servo and sensor noise that triple differences
#: of a 3.5 ms trajectory would otherwise amplify by (1/T)³.
JERK_CUTOFF_HZ = 6.0


#: The cut-offs [Hz] jerk is also reported at (None: unfiltered), so that a reader sees how
#: much the comparison depends on the filter.
JERK_CUTOFFS_HZ = (None, 3.0, 6.0, 12.0)


def jerk(times: NDArray, positions: NDArray, cutoff_hz: float | None = JERK_CUTOFF_HZ) -> NDArray:
    """Jerk (N, 3) [m/s³] of a tool trajectory sampled at even times.

    A zero-phase 4th-order Butterworth low-pass at `cutoff_hz`, then finite differences
    taken three times (central inside, one-sided at the ends).

    Parameters
    ----------
    times : numpy.ndarray, (N,)
        Sample times, evenly spaced [s].
    positions : numpy.ndarray, (N, 3)
        Tool positions [m].
    cutoff_hz : float or None
        Cut-off of the low-pass [Hz] (None: no filter).
    """
    period = float(np.median(np.diff(times)))
    derivative = positions
    if cutoff_hz is not None and 2.0 * cutoff_hz * period < 1.0 and len(times) > 30:
        b, a = butter(4, cutoff_hz, fs=1.0 / period)
        derivative = filtfilt(b, a, positions, axis=0)
    for _ in range(3):
        derivative = np.gradient(derivative, times, axis=0)
    return derivative


def demonstrate(
    controller: str,
    scene_seed: int,
    person_seed: int,
    out: Path | None = None,
    max_duration: float = 60.0,
    person: TeacherParams = PERSON,
    drive_train: DriveTrain = DRIVE_TRAIN,
    scenario: Callable[[SimCell, EventBus], None] | None = None,
) -> DemonstrationRun:
    """One demonstration of the insertion into the scene's target hole by the simulated person.

    The person (drawn from the person seed's own stream) and the F/T sensor's noise (the
    person seed's sensor stream) are the same whichever controller runs: two calls that
    differ only in `controller` differ only in the controller.

    Parameters
    ----------
    controller : str
        "ktc" (`teach_in_twin`, through a `hrca.cell.teaching.TeachingSession`) or "native"
        (`native_demonstration`: the native teach mode).
    scene_seed, person_seed : int
        Seeds of the scene and of the person (and the sensor's noise).
    out : pathlib.Path, optional
        Where to record the demonstration (HDF5).
    max_duration : float
        Longest demonstration [s].
    person : TeacherParams
        How the simulated person moves and pushes.
    drive_train : DriveTrain
        The native teach mode's drive train (unused with the KTC).
    scenario : callable, optional
        With the KTC, `teach_in_twin`'s hook: called with the cell and the session's event
        bus before it starts (e.g. `RerunRecorder.attach_twin`).

    Raises
    ------
    InvalidInputError
        If `controller` is not one of `CONTROLLERS`, or `scenario` is given with the native
        teach mode (it runs no session: there is no event stream).
    """
    if controller == "ktc":
        return teach_in_twin(scene_seed, person_seed, out, max_duration, person, scenario=scenario)
    if controller == "native":
        if scenario is not None:
            raise InvalidInputError("the native teach mode runs no session: no event stream")
        return native_demonstration(scene_seed, person_seed, out, max_duration, person, drive_train)
    raise InvalidInputError(f"controller must be one of {CONTROLLERS}, got {controller!r}")


def native_demonstration(
    scene_seed: int,
    person_seed: int,
    out: Path | None = None,
    max_duration: float = 60.0,
    person: TeacherParams = PERSON,
    drive_train: DriveTrain = DRIVE_TRAIN,
) -> DemonstrationRun:
    """One demonstration in the robot's native teach mode.

    Servos off, the simulated person back-drives the arm against `drive_train` (no F/T
    sensor in the loop; its readings are recorded). The arguments are `demonstrate`'s.
    """
    cell = SimCell.from_seed(scene_seed)
    hole = cell.scene.hole_poses()[cell.scene.target_hole]
    devices = twin_devices(cell, person_seed, camera=False)
    times, positions, forces = [], [], []
    with contextlib.ExitStack() as stack:
        stack.enter_context(devices)
        robot, sensor = devices.robot, devices.sensor
        cell.advance(0.1)
        hand = SimulatedTeacher(
            cell, robot.state().tool, hole, stream(person_seed, Stream.PERSON), person
        )
        writer = None
        if out is not None:  # closed complete at the end, left unfinished beside on an error
            writer = stack.enter_context(
                open_demonstration(out, TWIN_ROBOT, sensor, drive_train, hole)
            )
        with BackdriveMode(cell, drive_train):
            start = cell.time
            while not hand.done and cell.time - start < max_duration:
                hand.update()
                cell.advance(robot.period)
                state = robot.state()
                times.append(state.time)
                positions.append(state.tool.position.copy())
                forces.append(hand.hand_force())
                if writer is not None:
                    wrench = sensor.read().as_array()
                    writer.append(
                        state.time, state.tool, state.joints, wrench, np.zeros(6), state.tool
                    )
        hand.release()
        if writer is not None:
            writer.event(cell.time, "stop")
    moving = first_motion(np.array(positions))
    return DemonstrationRun(
        "native",
        np.array(times)[moving:],
        np.array(positions)[moving:],
        np.array(forces)[moving:],
        hand.done,
        "NONE",
        (hand.delay, hand.tremor_frequency),
    )


@dataclass(frozen=True)
class Statistic:
    """Mean, standard deviation and the values of one measure over the demonstrations.

    Parameters
    ----------
    mean, std : float
        Mean and sample standard deviation (ddof 1; 0 for one value).
    values : list of float
        The values.
    """

    mean: float
    std: float
    values: list[float]

    @classmethod
    def of(cls, values: list[float]) -> Statistic:
        """The statistic of `values`."""
        array = np.asarray(values, dtype=float)
        return cls(float(array.mean()), float(array.std(ddof=1) if array.size > 1 else 0.0), values)


def jerk_key(cutoff_hz: float | None) -> str:
    """The measure's name of the jerk norm at `cutoff_hz` (None: unfiltered)."""
    return "jerk_norm_raw" if cutoff_hz is None else f"jerk_norm_{cutoff_hz:g}hz"


def measures(run: DemonstrationRun) -> dict[str, float]:
    """The measures of one run, by name.

    Demonstration time [s], jerk norm (RMS of |jerk| [m/s³], after the 6 Hz low-pass),
    maximum jerk [m/s³], peak hand force [N], and the jerk norm at each of
    `JERK_CUTOFFS_HZ`.
    """
    magnitude = np.linalg.norm(jerk(run.times, run.positions), axis=1)
    figures = {
        "time_s": run.duration,
        "jerk_norm": float(np.sqrt(np.mean(magnitude**2))),
        "max_jerk": float(magnitude.max()),
        "peak_force_n": float(np.linalg.norm(run.hand_forces, axis=1).max()),
    }
    for cutoff in JERK_CUTOFFS_HZ:
        at_cutoff = np.linalg.norm(jerk(run.times, run.positions, cutoff), axis=1)
        figures[jerk_key(cutoff)] = float(np.sqrt(np.mean(at_cutoff**2)))
    return figures


@dataclass(frozen=True)
class ModelChoice:
    """The choices of the model the comparison depends on.

    Parameters
    ----------
    friction_scale : float
        Factor on the drive train's Coulomb and viscous friction.
    max_force, max_torque : float
        The person's force and torque caps [N], [N·m].
    """

    friction_scale: float = 1.0
    max_force: float = PERSON.max_force
    max_torque: float = PERSON.max_torque

    def person(self) -> TeacherParams:
        """The one person with these caps."""
        return replace(PERSON, max_force=self.max_force, max_torque=self.max_torque)

    def drive_train(self) -> DriveTrain:
        """The native teach mode's drive train with this friction."""
        return replace(
            DRIVE_TRAIN,
            coulomb=tuple(self.friction_scale * c for c in DRIVE_TRAIN.coulomb),
            viscous=tuple(self.friction_scale * v for v in DRIVE_TRAIN.viscous),
        )


#: The sensitivity table: native friction × 0.5, 1, 1.5 with the person's force cap at 70 and
#: 140 N, and the torque cap at 8 and 25 N·m.
SENSITIVITY = (
    *(ModelChoice(scale, cap) for cap in (70.0, 140.0) for scale in (0.5, 1.0, 1.5)),
    ModelChoice(max_torque=8.0),
    ModelChoice(max_torque=25.0),
)


def compare(
    n_demos: int,
    scene_seed: int = 0,
    choice: ModelChoice = ModelChoice(),
    out_dir: Path | None = None,
    progress: Callable[[str, int], None] | None = None,
    max_duration: float = 60.0,
) -> dict[str, dict]:
    """`n_demos` people (person seeds 100, 101, ...) each teach once with each controller.

    Into the scene's target hole; for every person both demonstrations share the person and
    the sensor's draws. Demonstrations (each up to `max_duration` [s]) are written to
    DIR/<controller>_<i>.h5 if `out_dir` is given.

    Returns
    -------
    dict
        Per controller: each measure's statistics over the demonstrations that ended
        inserted (None if none did; values in the order of those people), the count and the
        per-person flags of the insertions, and the safety stops.
    """
    results: dict[str, dict] = {}
    for controller in CONTROLLERS:
        rows, inserted, stops = [], [], []
        for i in range(n_demos):
            out = None if out_dir is None else out_dir / f"{controller}_{i}.h5"
            run = demonstrate(
                controller,
                scene_seed,
                100 + i,
                out,
                max_duration,
                choice.person(),
                choice.drive_train(),
            )
            rows.append(measures(run))
            inserted.append(run.inserted)
            stops.append(run.stop)
            if progress is not None:
                progress(controller, i)
        done = [row for row, ok in zip(rows, inserted, strict=True) if ok]
        results[controller] = {
            key: vars(Statistic.of([row[key] for row in done])) if done else None for key in rows[0]
        }
        results[controller] |= {"success": sum(inserted), "inserted": inserted, "stops": stops}
    return results


def teaching_experiment(
    n_demos: int,
    out_dir: Path,
    scene_seed: int = 0,
    progress: Callable[[str, int], None] | None = None,
    sensitivity: bool = False,
) -> dict[str, Any]:
    """Tables I and II: `n_demos` people teach with each controller (`compare`).

    From the same start pose into the same hole, with the model's choices as they are and,
    with `sensitivity`, for each of `SENSITIVITY`. Writes each demonstration of the main
    comparison (DIR/<controller>_<i>.h5), DIR/results.json, DIR/report.md and
    DIR/ktc_forces.png into `out_dir` (DIR, made if missing); returns the results.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    nominal = compare(n_demos, scene_seed, ModelChoice(), out_dir, progress)
    results: dict[str, Any] = {
        "format": "hrca.experiment.ktc",
        "version": 2,
        "demos": n_demos,
        "scene_seed": scene_seed,
        "person": asdict(PERSON),
        **nominal,
    }
    if sensitivity:  # the nominal row is the comparison above (the runs are deterministic)
        results["sensitivity"] = [
            {
                **vars(choice),
                **(
                    nominal
                    if choice == ModelChoice()
                    else compare(n_demos, scene_seed, choice, None, progress)
                ),
            }
            for choice in SENSITIVITY
        ]
    write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(report(results), encoding="utf-8")
    first = demonstrate("ktc", scene_seed, 100)
    plot_forces(first, out_dir / "ktc_forces.png")
    return results


PAPER = {
    "time_s": ("17.17 ± 0.76", "24.66 ± 3.25"),
    "jerk_norm": ("6.71 ± 0.16", "10.55 ± 1.11"),
    "max_jerk": ("—", "—"),
    "peak_force_n": ("≈ 12", "> 50"),
}

#: Columns of the sensitivity table: (measure, heading).
_SENSITIVITY_COLUMNS = (
    ("time_s", "time [s]"),
    ("jerk_norm", "jerk 6 Hz"),
    ("jerk_norm_raw", "jerk raw"),
    ("peak_force_n", "peak force [N]"),
)


def _pm(statistic: dict[str, Any] | None, digits: int = 2) -> str:
    if statistic is None:
        return "—"
    return f"{statistic['mean']:.{digits}f} ± {statistic['std']:.{digits}f}"


def report(results: dict[str, Any]) -> str:
    """The Markdown report of the experiment, beside the paper's figures."""
    n_demos = results["demos"]
    lines = [
        "# Teaching experiment: KTC against the native teach mode (Tables I and II)",
        "",
        f"{n_demos} simulated people (hrca.sim.teacher, person seeds 100–{99 + n_demos}) each "
        "teach once with each controller, in the MuJoCo twin. The person, its random draws and "
        "the sensor's noise are the same in both arms: only the controller differs. Every "
        "figure comes from hrca's models of the arm, its drive-train friction "
        "(hrca.sim.drive_train), the F/T sensor and the person, not from a person on a "
        "real robot. Jerk: finite differences of the tool trajectory taken three times, "
        f"after a {JERK_CUTOFF_HZ:g} Hz zero-phase low-pass unless said otherwise; jerk norm = "
        "RMS of its magnitude [m/s³] (the paper's unit and filter are not stated). Measures "
        "are over the demonstrations that ended with the bolt inserted (within 60 s).",
        "",
        "| measure | KTC (hrca) | native (hrca) | KTC (paper) | native (paper) |",
        "|---|---:|---:|---:|---:|",
    ]
    for key, (ktc_paper, native_paper) in PAPER.items():
        lines.append(
            f"| {key} | {_pm(results['ktc'][key])} | {_pm(results['native'][key])} | "
            f"{ktc_paper} | {native_paper} |"
        )
    lines.append(
        f"| inserted | {results['ktc']['success']}/{n_demos} | "
        f"{results['native']['success']}/{n_demos} | | |"
    )
    lines += ["", "Jerk norm [m/s³] by low-pass cut-off:", ""]
    lines += ["| cut-off | KTC | native |", "|---|---:|---:|"]
    for cutoff in JERK_CUTOFFS_HZ:
        key = jerk_key(cutoff)
        name = "none" if cutoff is None else f"{cutoff:g} Hz"
        lines.append(f"| {name} | {_pm(results['ktc'][key])} | {_pm(results['native'][key])} |")
    if "sensitivity" in results:
        lines += [
            "",
            "Sensitivity (the same people; friction scales the native drive train's Coulomb "
            "and viscous friction; caps are the person's):",
            "",
            "| friction × | force cap [N] | torque cap [N·m] | arm | "
            + " | ".join(heading for _, heading in _SENSITIVITY_COLUMNS)
            + " | inserted |",
            "|---:|---:|---:|---|" + "---:|" * (len(_SENSITIVITY_COLUMNS) + 1),
        ]
        for row in results["sensitivity"]:
            for controller in CONTROLLERS:
                cells = " | ".join(_pm(row[controller][key], 1) for key, _ in _SENSITIVITY_COLUMNS)
                lines.append(
                    f"| {row['friction_scale']:g} | {row['max_force']:g} | "
                    f"{row['max_torque']:g} | {controller} | {cells} | "
                    f"{row[controller]['success']}/{n_demos} |"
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

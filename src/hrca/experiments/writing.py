"""The paper's contact-rich example in the twin: a person writes a short word on a whiteboard
by guiding the bolt's tip in x and y with the KTC, while z is force-controlled, pressing the
tip on the board with a set force.

The board is a solid plate lying on the table (`BoardPlate(solid=True)`); the KTC runs with
the rotations locked, x and y admittance-controlled (the hand's push) and z under force
control (`KTCGains.setpoint`: the robot presses until the board pushes back with the set
force). The simulated hand is a spring-damper in x and y that follows the word's strokes at
a writing speed, with tremor; it leaves z to the robot. Figures come from the twin's models.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

import hrca.sim  # noqa: F401  (chooses MuJoCo's GL backend: before mujoco is imported)
from hrca.cell.twin.devices import calibrate_tool_load
from hrca.control.admittance import AdmittanceController, KTCGains, SafetyLimits
from hrca.control.motion import move_to
from hrca.control.teaching import run_teaching
from hrca.devices import RobotMode
from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.jsonfile import write_json
from hrca.profiles import smoothstep
from hrca.randomness import Stream, stream
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import SimForceTorqueSensor
from hrca.sim.model import BOARD_NAME, BoardPlate
from hrca.sim.robot import SimRobot
from hrca.sim.scene import sample_scene

# isort: off
import mujoco  # after hrca.sim, which chooses its GL backend

# isort: on

#: Single-stroke glyphs, (x, y) in letter heights, starting and ending on the baseline so that
#: letters join as in cursive writing.
GLYPHS: dict[str, tuple[tuple[float, float], ...]] = {
    "h": ((0, 0), (0, 1), (0, 0), (0, 0.35), (0.15, 0.5), (0.4, 0.5), (0.5, 0.35), (0.5, 0)),
    "r": ((0, 0), (0, 0.5), (0, 0.3), (0.15, 0.47), (0.35, 0.5)),
    "c": ((0.4, 0.42), (0.25, 0.5), (0.08, 0.42), (0, 0.25), (0.08, 0.08), (0.25, 0), (0.45, 0.05)),
    "a": (
        (0.45, 0.3),
        (0.3, 0.5),
        (0.1, 0.45),
        (0, 0.25),
        (0.1, 0.05),
        (0.3, 0),
        (0.45, 0.15),
        (0.45, 0.5),
        (0.45, 0),
    ),
    "o": (
        (0.25, 0),
        (0.05, 0.1),
        (0, 0.25),
        (0.05, 0.4),
        (0.25, 0.5),
        (0.45, 0.4),
        (0.5, 0.25),
        (0.45, 0.1),
        (0.25, 0),
    ),
    "l": ((0, 0), (0, 1), (0, 0)),
}
#: The board: centre of its face in the base frame [m], size [m].
BOARD_CENTRE = (0.40, 0.26, 0.06)
BOARD_SIZE = (0.24, 0.16)
#: How far above the board [m] a felt-tip marker on the bolt would still leave ink.
MARKER_REACH = 0.0005
#: Time [s] given to pressing the tip onto the board before the hand moves.
PRESS_ON = 2.0
#: The robot's Cartesian stiffness while writing (tool frame, N/m and N·m/rad): the KTC
#: commands the spring's anchor, and z presses through a soft spring, as a compliance
#: controller lets a position-controlled arm touch a stiff surface without chatter.
WRITING_STIFFNESS = (4000.0, 4000.0, 1500.0, 40.0, 40.0, 40.0)
#: Axes of the KTC while writing: x, y and z translate, rotations locked.
WRITING_DOFS = (True, True, True, False, False, False)


def word_path(word: str, height: float = 0.03, spacing: float = 0.15) -> NDArray:
    """The word as one joined polyline (N, 2) [m] in the board's plane, from (0, 0).

    Letters `height` [m] high, `spacing` letter heights apart.

    Raises
    ------
    InvalidInputError
        For an empty word or a letter without a glyph (the message lists those there are).
    """
    if not word:
        raise InvalidInputError("the word must have at least one letter")
    points, x = [], 0.0
    for letter in word:
        if letter not in GLYPHS:
            raise InvalidInputError(
                f"no glyph for {letter!r}; letters available: {''.join(sorted(GLYPHS))}"
            )
        glyph = np.array(GLYPHS[letter], dtype=float)
        points.extend(glyph + np.array([x, 0.0]))
        x += glyph[:, 0].max() + spacing
    path = height * np.array(points)
    keep = np.r_[True, np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-12]
    return path[keep]


def _resample(path: NDArray, speed: float, period: float) -> NDArray:
    """Points (M, 2) every `period` [s] along `path`, at a mean `speed` [m/s].

    With a smooth start and stop (`smoothstep` in the arc length).
    """
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    n = max(2, int(np.ceil(arc[-1] / speed / period)))
    s = arc[-1] * smoothstep(np.linspace(0.0, 1.0, n))
    return np.stack([np.interp(s, arc, path[:, k]) for k in range(2)], axis=1)


@dataclass(frozen=True)
class WritingRun:
    """What was written.

    Parameters
    ----------
    times : numpy.ndarray, (N,)
        Time of each control cycle [s].
    tips : numpy.ndarray, (N, 3)
        Tip positions, base frame [m].
    contact_force : numpy.ndarray, (N,)
        The board's normal force on the tip [N].
    intended : numpy.ndarray, (M, 2)
        The intended path, base x and y [m].
    board_height : float
        Height of the board's face, base z [m].
    setpoint : float
        The force setpoint [N].
    """

    times: NDArray
    tips: NDArray
    contact_force: NDArray
    intended: NDArray
    board_height: float
    setpoint: float


def write_word(
    word: str = "hrca",
    force: float = 5.0,
    speed: float = 0.02,
    seed: int = 0,
) -> WritingRun:
    """Write `word` on the twin's whiteboard.

    z presses with `force` [N], the simulated hand moves the tip along the letters at about
    `speed` [m/s]; `seed` draws the scene, the hand's tremor and the sensor's noise.

    Raises
    ------
    InvalidInputError
        If `force` is not in [0.5, 40] N, or the word cannot be written (`word_path`).
    """
    if not 0.5 <= force <= 40.0:
        raise InvalidInputError(f"force must be in [0.5, 40] N, got {force}")
    centre = np.array(BOARD_CENTRE)
    board = BoardPlate(Pose(centre), BOARD_SIZE, (240, 160), solid=True)
    cell = SimCell(sample_scene(seed, randomize_appearance=False), board=board)
    person = stream(seed, Stream.PERSON)
    path = word_path(word)
    path = path - 0.5 * (path.min(axis=0) + path.max(axis=0)) + centre[:2]
    down = np.array([0.0, 1.0, 0.0, 0.0])  # bolt pointing down
    board_geom = cell.model.geom(BOARD_NAME).id
    tremor_phase = person.uniform(0, 2 * np.pi, 2)
    tremor_frequency = person.uniform(8.0, 12.0)
    with (
        SimRobot(cell) as robot,
        SimForceTorqueSensor(cell, stream(seed, Stream.FT_NOISE)) as sensor,
    ):
        cell.advance(0.1)
        gains = KTCGains(
            stiffness=(2000.0, 2000.0, 1e9, 60.0, 60.0, 60.0),
            accommodation=(0.012, 0.012, 0.004, 0.25, 0.25, 0.25),
            dofs=WRITING_DOFS,
            setpoint=(0.0, 0.0, force, 0.0, 0.0, 0.0),
        )
        low = (0.15, -0.6, centre[2] - 0.01)
        limits = SafetyLimits(workspace=(low, (0.85, 0.6, 0.9)))
        ktc = AdmittanceController(gains, limits, robot.period, sensor.T_tool_sensor)
        ktc.set_load(calibrate_tool_load(robot, sensor))
        move_to(robot, Pose([*path[0], centre[2] + 0.002], down), speed=0.15)
        robot.set_mode(RobotMode.STIFFNESS, np.array(WRITING_STIFFNESS))
        ktc.tare(sensor.read().as_array(), robot.state().tool)
        intended = _resample(path, speed, robot.period)
        settle = round(PRESS_ON / robot.period)  # press onto the board before moving
        plan = np.vstack([np.repeat(intended[:1], settle, axis=0), intended])
        times, tips, forces = [], [], []
        k = 0

        def on_cycle(state, wrench, step) -> bool:
            nonlocal k
            target = plan[min(k, len(plan) - 1)]
            tool = cell.tool_pose().position
            tool_velocity, _ = cell.tool_velocity()
            tremor = 0.3 * np.sin(2 * np.pi * tremor_frequency * cell.time + tremor_phase)
            hand = 800.0 * (target - tool[:2]) - 60.0 * tool_velocity[:2] + tremor
            cell.push(np.array([*hand, 0.0]))
            times.append(state.time)
            tips.append(tool.copy())
            forces.append(_normal_force(cell, board_geom))
            k += 1
            return k >= len(plan) + settle

        run_teaching(robot, sensor, ktc, on_cycle, max_duration=len(plan) * robot.period + 10.0)
        cell.push(np.zeros(3))
    return WritingRun(
        np.array(times), np.array(tips), np.array(forces), intended, float(centre[2]), force
    )


def _normal_force(cell: SimCell, geom: int) -> float:
    """Sum of the normal forces [N] of the contacts on `geom` now."""
    total, force = 0.0, np.empty(6)
    for i in range(cell.data.ncon):
        contact = cell.data.contact[i]
        if geom in (contact.geom1, contact.geom2):
            mujoco.mj_contactForce(cell.model, cell.data, i, force)
            total += force[0]
    return total


def writing_measures(run: WritingRun) -> dict:
    """The measures of a run, by name.

    Contact force while writing (mean, std, min, max [N]), the share of the strokes written
    in contact, and the trace's distance from the intended letters (median, 95th percentile,
    max [mm]).
    """
    moving = slice(round(PRESS_ON / np.median(np.diff(run.times))), None)  # after pressing on
    force = run.contact_force[moving]
    tips = run.tips[moving, :2]
    segments = run.intended
    distance = np.min(np.linalg.norm(tips[:, None, :] - segments[None, ::5, :], axis=2), axis=1)
    return {
        "contact_force_n": {
            "mean": float(force.mean()),
            "std": float(force.std()),
            "min": float(force.min()),
            "max": float(force.max()),
        },
        "setpoint_n": run.setpoint,
        "in_contact": float(np.mean(force > 0.1)),
        "trace_error_mm": {
            "median": float(1000 * np.median(distance)),
            "p95": float(1000 * np.percentile(distance, 95)),
            "max": float(1000 * distance.max()),
        },
        "duration_s": float(run.times[-1] - run.times[0]),
    }


def writing_experiment(out_dir: Path, word: str = "hrca", force: float = 5.0) -> dict:
    """Write `word` with `force` [N] and save the figures and the results.

    DIR/strokes.png (the trace on the board), DIR/force.png, and DIR/results.json and
    DIR/report.md with `writing_measures`, into `out_dir` (DIR, made if missing); returns
    the results.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    run = write_word(word, force)
    results = {"format": "hrca.experiment.writing", "version": 1, "word": word}
    results.update(writing_measures(run))
    write_json(out_dir / "results.json", results)

    pen = run.tips[:, 2] < run.board_height + MARKER_REACH  # where a felt tip leaves ink
    figure, axis = plt.subplots(figsize=(8, 3))
    axis.plot(1000 * run.intended[:, 0], 1000 * run.intended[:, 1], color="0.8", lw=6)
    trace = np.where(pen[:, None], run.tips[:, :2], np.nan)
    axis.plot(1000 * trace[:, 0], 1000 * trace[:, 1], "k", lw=1.5)
    axis.set_aspect("equal")
    axis.set_xlabel("x [mm]")
    axis.set_ylabel("y [mm]")
    axis.set_title(
        f"'{word}' written with z under force control (grey: intended; black: tip within 0.5 mm)"
    )
    figure.tight_layout()
    figure.savefig(out_dir / "strokes.png", dpi=120)
    plt.close(figure)

    figure, axis = plt.subplots(figsize=(8, 3))
    axis.plot(run.times - run.times[0], run.contact_force, lw=0.8)
    axis.axhline(force, color="k", ls="--", lw=0.8)
    axis.set_xlabel("time [s]")
    axis.set_ylabel("board force [N]")
    figure.tight_layout()
    figure.savefig(out_dir / "force.png", dpi=120)
    plt.close(figure)

    f, e = results["contact_force_n"], results["trace_error_mm"]
    (out_dir / "report.md").write_text(
        "# Writing on a whiteboard with z under force control\n\n"
        f"Word '{word}', set force {force:.1f} N, in the MuJoCo twin (simulated hand, "
        "simulated sensor): the figures come from hrca's models.\n\n"
        f"- board force while writing: {f['mean']:.2f} ± {f['std']:.2f} N "
        f"(min {f['min']:.2f}, max {f['max']:.2f})\n"
        f"- written in contact: {100 * results['in_contact']:.1f} % of the time\n"
        f"- trace off the intended letters: median {e['median']:.2f} mm, "
        f"95 % {e['p95']:.2f} mm, max {e['max']:.2f} mm\n"
        f"- duration: {results['duration_s']:.1f} s\n",
        encoding="utf-8",
    )
    return results

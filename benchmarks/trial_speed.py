"""Cost of one generalisation trial in the twin (`assemble_in_twin`, as
`hrca experiment generalization` runs it), this checkout against an older one, side by side.

Two worker processes, one per source tree (this checkout's src/, and a baseline's: by default
the commit before the trial-speed work, unpacked with ``git archive``), each set up as a
trial worker is (one torch thread, the detector made once) and then given the same seeds in
turn, interleaved: old, new, old, new, ... Each reports its set-up, then per trial its wall
and CPU seconds (the process's, the renderer's threads included) and its row of results; the
rows are compared (booleans, holes and messages equal; the largest difference of each
figure). Then one more trial on each side with every component timed (exclusive wall time:
physics mj_step, the F/T model, IK, model build, camera, detector, DMP, worker, the step
loop and the robot's command; the rest is the task's and session's Python), and the
projection of 1000 trials on 2 workers (set-up, with what a worker's first trial costs more
— an untimed warm-up trial of the seed before — + 500 × CPU per trial per worker, each on a
core of its own).

Run:  python benchmarks/trial_speed.py [--trials 6] [--detector learned|classical]
          [--baseline REV | --against SRC_DIR] [--skill SKILL.json]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: The commit before the trial-speed work.
BASELINE = "5646091"
FIRST_SEED = 1000


# -- the child: one worker process of one source tree --------------------------------------


class Timers:
    """Exclusive wall time per component: a wrapped call's time, less that of the wrapped
    calls inside it."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self._stack: list[list[float]] = []

    def wrap(self, owner: Any, name: str, component: str) -> None:
        function = getattr(owner, name)
        timers = self

        def timed(*args, **kwargs):
            frame = [time.perf_counter(), 0.0]
            timers._stack.append(frame)
            try:
                return function(*args, **kwargs)
            finally:
                timers._stack.pop()
                elapsed = time.perf_counter() - frame[0]
                timers.totals[component] = timers.totals.get(component, 0.0) + elapsed - frame[1]
                if timers._stack:
                    timers._stack[-1][1] += elapsed

        setattr(owner, name, timed)


def instrument(timers: Timers) -> None:
    """Time the twin's components (the names exist in the old tree and the new one)."""
    import mujoco

    from hrca.assembly.skill import Skill
    from hrca.sim import cell, ik, robot, worker
    from hrca.sim.camera import SimRGBDCamera
    from hrca.sim.ft_sensor import SimForceTorqueSensor

    timers.wrap(mujoco, "mj_step", "physics: mj_step")
    timers.wrap(cell, "cell_model", "model: MjSpec build + compile")
    timers.wrap(cell.SimCell, "__init__", "model: MjData, IK, reset")
    timers.wrap(cell.SimCell, "step", "per-step loop (listeners' calls, mj_kinematics)")
    timers.wrap(cell.SimCell, "_carry_bolt", "per-step: bolt gravity load, push")
    timers.wrap(cell.SimCell, "_apply_push", "per-step: bolt gravity load, push")
    for method in ("_on_step", "read", "tare"):
        timers.wrap(SimForceTorqueSensor, method, "F/T sensor model")
    timers.wrap(ik.InverseKinematics, "solve", "IK")
    timers.wrap(robot.SimRobot, "command", "robot: command, state, modes")
    timers.wrap(robot.SimRobot, "state", "robot: command, state, modes")
    timers.wrap(robot.SimRobot, "set_mode", "robot: command, state, modes")
    timers.wrap(robot.SimRobot, "hold", "robot: command, state, modes")
    timers.wrap(worker.SimulatedWorker, "_act", "simulated worker")
    timers.wrap(SimRGBDCamera, "connect", "camera: GL context + renderer")
    timers.wrap(SimRGBDCamera, "close", "camera: GL context + renderer")
    timers.wrap(SimRGBDCamera, "capture", "camera: render colour + depth + segmentation")
    timers.wrap(Skill, "plan", "DMP rollout (plan)")


def child() -> None:
    """Set up as a trial worker, then run the seeds read from stdin, one JSON line each."""
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    import torch

    torch.set_num_threads(1)
    from hrca.assembly.skill import Skill
    from hrca.cell.twin.assembly import assemble_in_twin
    from hrca.experiments.generalization import trial_record
    from hrca.vision.pipeline import make_detector

    skill_path, detector_name = sys.argv[2], sys.argv[3]
    skill = Skill.load(Path(skill_path))
    detector = make_detector(detector_name, True)
    timers = Timers()

    class Find:
        """The detector, as a callable whose class the timers can wrap."""

        def __call__(self, frame):
            return detector(frame)

    _emit(
        {
            "setup_wall": time.perf_counter() - start_wall,
            "setup_cpu": time.process_time() - start_cpu,
            "src": str(Path(sys.modules["hrca"].__file__).parent),
        }
    )
    instrumented = False
    for line in sys.stdin:
        request = json.loads(line)
        if request.get("breakdown") and not instrumented:
            instrument(timers)
            timers.wrap(Find, "__call__", "detection (the detector)")
            instrumented = True
        timers.totals.clear()
        wall, cpu = time.perf_counter(), time.process_time()
        run = assemble_in_twin(skill, request["seed"], Find() if instrumented else detector)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        result: dict[str, Any] = {
            "seed": request["seed"],
            "wall": wall,
            "cpu": cpu,
            "row": trial_record(run),
            "simulated_s": _sim_time(run),
        }
        if instrumented:
            result["breakdown"] = dict(timers.totals)
        _emit(result)


def _sim_time(run) -> float:
    """Simulated seconds of the run: its step log's last end."""
    ends = [step.end for step in run.outcome.log if step.end == step.end]
    return max(ends) if ends else 0.0


def _emit(document: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(document) + "\n")
    sys.stdout.flush()


# -- the parent ----------------------------------------------------------------------------


class Worker:
    """A child process on one source tree."""

    def __init__(self, label: str, src: Path, skill: Path, detector: str) -> None:
        self.label = label
        env = dict(os.environ, PYTHONPATH=str(src))
        self.process = subprocess.Popen(
            [sys.executable, __file__, "--child", str(skill), detector],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            cwd=str(src.parent),
        )
        self.setup = self._receive()
        self.warmup: dict[str, Any] = {}
        self.results: list[dict[str, Any]] = []

    def run(self, seed: int, breakdown: bool = False) -> dict[str, Any]:
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps({"seed": seed, "breakdown": breakdown}) + "\n")
        self.process.stdin.flush()
        return self._receive()

    def _receive(self) -> dict[str, Any]:
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        if not line:
            raise SystemExit(f"the {self.label} worker ended (exit {self.process.wait()})")
        return json.loads(line)

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        self.process.wait(timeout=60)


def _cpu() -> str:
    """The CPU's model name (Linux), else the machine type."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def unpack(revision: str, into: Path) -> Path:
    """src/ of `revision` of this repository, unpacked under `into`; its path."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", revision, "src"],
        capture_output=True,
        check=True,
    ).stdout
    target = into / f"baseline-{revision}"
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(target, filter="data")
    return target / "src"


def compare(old: list[dict], new: list[dict]) -> tuple[list[str], dict[str, float]]:
    """Rows that differ in a boolean, hole or message, and the largest difference of each
    figure."""
    mismatches, worst = [], {}
    for a, b in zip(old, new, strict=True):
        for key, value in a["row"].items():
            other = b["row"][key]
            if isinstance(value, float) and isinstance(other, float):
                worst[key] = max(worst.get(key, 0.0), abs(value - other))
            elif value != other:
                mismatches.append(f"seed {a['seed']} {key}: {value!r} → {other!r}")
    return mismatches, worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=6, help="seeds per side (default 6)")
    parser.add_argument("--detector", default="learned", help="learned or classical")
    parser.add_argument("--baseline", default=BASELINE, help="git revision of the old side")
    parser.add_argument("--against", type=Path, help="a src/ folder for the old side instead")
    parser.add_argument("--skill", type=Path, help="skill file (default: teach one first)")
    parser.add_argument("--first-seed", type=int, default=FIRST_SEED)
    parser.add_argument("--no-breakdown", action="store_true", help="skip the timed trial")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="hrca-trial-speed-") as tmp:
        tmp_path = Path(tmp)
        old_src = args.against or unpack(args.baseline, tmp_path)
        skill = args.skill
        if skill is None:
            sys.path.insert(0, str(ROOT / "src"))
            from hrca.cell.twin.teaching import demonstrate_and_learn

            print("teaching the demonstration (about 20 s) ...", flush=True)
            skill = tmp_path / "skill.json"
            demonstrate_and_learn(tmp_path / "taught").save(skill)
        print(
            f"machine: {_cpu()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; load {os.getloadavg()[0]:.2f}"
        )
        workers = {
            "old": Worker("old", Path(old_src).resolve(), skill, args.detector),
            "new": Worker("new", ROOT / "src", skill, args.detector),
        }
        seeds = range(args.first_seed, args.first_seed + args.trials)
        try:
            # A worker's first trial pays once for what it loads on first use (numba's
            # compiled DMP, compiled anew for an unpacked baseline; Triton; the first GL
            # context): one warm-up trial each, counted with the set-up.
            for worker in workers.values():
                worker.warmup = worker.run(args.first_seed - 1)
                print(
                    f"  {worker.label} warm-up seed {args.first_seed - 1}: "
                    f"{worker.warmup['cpu']:.2f} s CPU",
                    flush=True,
                )
            for seed in seeds:
                for worker in workers.values():
                    worker.results.append(worker.run(seed))
                    r = worker.results[-1]
                    print(
                        f"  {worker.label} seed {seed}: {r['wall']:.2f} s wall, "
                        f"{r['cpu']:.2f} s CPU, success {r['row']['success']}",
                        flush=True,
                    )
            breakdowns = {}
            if not args.no_breakdown:
                for label, worker in workers.items():
                    breakdowns[label] = worker.run(args.first_seed, breakdown=True)
        finally:
            for worker in workers.values():
                worker.close()
        report(args, workers, breakdowns)


def report(args, workers: dict[str, Worker], breakdowns: dict[str, dict]) -> None:
    print(
        f"\n{args.trials} trials per side, the {args.detector} detector, interleaved; "
        f"load after: {os.getloadavg()[0]:.2f}"
    )
    summary = {}
    for label, worker in workers.items():
        walls = [r["wall"] for r in worker.results]
        cpus = [r["cpu"] for r in worker.results]
        wall, cpu = sum(walls) / len(walls), sum(cpus) / len(cpus)
        first = worker.warmup["cpu"] - cpu  # what the first trial costs more
        setup = worker.setup["setup_cpu"] + first
        projected = setup + 500 * cpu
        summary[label] = cpu
        print(
            f"{label:>4}: {wall:.2f} s wall, {cpu:.2f} s CPU per trial; set-up "
            f"{worker.setup['setup_wall']:.1f} s wall, {worker.setup['setup_cpu']:.1f} s CPU, "
            f"+ {first:.1f} s CPU in its first trial; 1000 trials on 2 workers ≈ "
            f"{projected / 60:.1f} min  ({worker.setup['src']})"
        )
    print(f"CPU per trial new ÷ old: {summary['new'] / summary['old']:.2f}")
    mismatches, worst = compare(workers["old"].results, workers["new"].results)
    print(
        "rows: "
        + (
            "booleans, holes and messages equal"
            if not mismatches
            else f"{len(mismatches)} differ: " + "; ".join(mismatches)
        )
    )
    print(
        "largest difference per figure: "
        + ", ".join(f"{k} {v:.3g}" for k, v in sorted(worst.items()))
    )
    if not breakdowns:
        return
    print(
        f"\nwhere a trial's time goes (seed {args.first_seed}, exclusive wall time, "
        "timers on; s per trial and share):"
    )
    parts = {}
    for label, result in breakdowns.items():
        totals = dict(result["breakdown"])
        totals["task + session Python (the rest)"] = result["wall"] - sum(totals.values())
        parts[label] = (totals, result["wall"])
    names = sorted(
        set(parts["old"][0]) | set(parts["new"][0]), key=lambda k: -parts["old"][0].get(k, 0.0)
    )
    print(f"{'component':52s} {'old s':>7s} {'share':>6s} {'new s':>7s} {'share':>6s}")
    for name in names:
        cells = []
        for label in ("old", "new"):
            totals, wall = parts[label]
            value = totals.get(name, 0.0)
            cells.append(f"{value:7.3f} {100 * value / wall:5.1f}%")
        print(f"{name:52s} {' '.join(cells)}")
    for label in ("old", "new"):
        result = breakdowns[label]
        totals, wall = parts[label]
        steps = result["simulated_s"] / 0.001
        physics = totals.get("physics: mj_step", 0.0)
        print(
            f"{label}: {wall:.2f} s wall with timers; {result['simulated_s']:.2f} simulated s "
            f"= {steps:.0f} physics steps × {1e6 * physics / steps:.0f} µs = {physics:.2f} s"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child()
    else:
        main()

"""Sweeps: a grid or random search over named parameters of the twin's assembly (the camera's
calibration error, the holes' clearance, the insertion's stiffness, the search, the bar's
placement ranges, the detector), each point a set of trials.

Every point runs the same scene seeds (FIRST_SEED on), so points differ only in the
parameters: the same placements, holes, noise and calibration-error directions (a range's
draw is the same fraction of it at every point). Each finished trial is appended to
DIR/trials.jsonl and flushed to the disk; a sweep started again with the same spec, skill and
DIR carries on from there (a different spec is refused). The table: DIR/results.json (format
``hrca.sweep``), DIR/report.md and a plot per parameter (DIR/sweep_<name>.png).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import tempfile
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.search import SearchSettings
from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskSettings
from hrca.cell.twin.teaching import teach_in_twin
from hrca.control.admittance import KTCGains
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.experiments.miscalibration import miscalibrated_run, outcome_row
from hrca.experiments.trials import run_trials, worker_detector
from hrca.files import write_error
from hrca.jsonfile import read_json, write_json
from hrca.recording import read_demonstration
from hrca.sim.scene import BarGeometry, PlacementRanges
from hrca.vision.pipeline import DETECTORS, Detector

FORMAT, VERSION = "hrca.sweep", 1
SPEC_FORMAT = "hrca.sweep.spec"
#: Scene seeds of every point's trials start here (others: demonstration 0, generalisation
#: 1000, detection range 2000, miscalibration 3000 and 4000, moving bar 5000).
FIRST_SEED = 6000
#: The search's settings by the name a sweep gives them (None: no search).
SEARCHES: dict[str, SearchSettings | None] = {
    "off": None,
    "admittance": SearchSettings(mode="admittance"),
    "stiffness": SearchSettings(mode="stiffness"),
}
_TASK, _RANGES, _BAR, _KTC = TaskSettings(), PlacementRanges(), BarGeometry(), KTCGains()


@dataclass(frozen=True)
class Parameter:
    """A parameter a sweep can vary.

    Parameters
    ----------
    name : str
    help : str
        What it is, with its unit.
    default : float or str
        Its value where a sweep does not vary it.
    low, high : float
        The values allowed (numbers; inclusive unless `open_low`).
    choices : tuple of str
        The values allowed (names); empty for numbers.
    open_low : bool
        Whether `low` itself is excluded.
    """

    name: str
    help: str
    default: float | str
    low: float = 0.0
    high: float = math.inf
    choices: tuple[str, ...] = ()
    open_low: bool = False

    def check(self, value: Any) -> float | str:
        """`value` as this parameter's type, or InvalidInputError saying what is allowed."""
        if self.choices:
            if value not in self.choices:
                raise InvalidInputError(
                    f"{self.name} must be one of {list(self.choices)}, got {value!r}"
                )
            return str(value)
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{self.name} must be a number, got {value!r}") from None
        below = number <= self.low if self.open_low else number < self.low
        if not math.isfinite(number) or below or number > self.high:
            bound = "(" if self.open_low else "["
            raise InvalidInputError(
                f"{self.name} must be in {bound}{self.low:g}, {self.high:g}], got {value!r}"
            )
        return number


#: The parameters, by name.
PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter(
            "calibration_error_mm",
            "the camera's extrinsics off by this much [mm], along a direction drawn per seed",
            0.0,
            high=50.0,
        ),
        Parameter(
            "calibration_error_deg",
            "the camera's extrinsics turned by this much [deg], about an axis drawn per seed",
            0.0,
            high=30.0,
        ),
        Parameter(
            "clearance_mm",
            "the holes' diameter less the bolt's [mm]",
            round(1e3 * _BAR.clearance, 9),
            high=1e3 * _BAR.bolt_diameter / 2,
            open_low=True,
        ),
        Parameter(
            "insertion_stiffness_xy",
            "the insertion's lateral Cartesian stiffness, tool x and y [N/m]",
            _TASK.stiffness[0],
            high=1e5,
            open_low=True,
        ),
        Parameter(
            "insertion_stiffness_z",
            "the insertion's axial Cartesian stiffness, tool z [N/m]",
            _TASK.stiffness[2],
            high=1e5,
            open_low=True,
        ),
        Parameter(
            "insertion_stiffness_rot",
            "the insertion's rotational stiffness, about the tool's axes [N·m/rad]",
            _TASK.stiffness[3],
            high=1e4,
            open_low=True,
        ),
        Parameter(
            "search",
            "the force-guided search when the bolt stops on the bar (off, or its mode)",
            "admittance",
            choices=tuple(SEARCHES),
        ),
        Parameter(
            "placement_x_mm",
            "the bar's centre placed within ± this of the range's middle, base x [mm]",
            round(1e3 * (_RANGES.x[1] - _RANGES.x[0]) / 2, 9),
            high=100.0,
        ),
        Parameter(
            "placement_y_mm",
            "the bar's centre placed within ± this of the range's middle, base y [mm]",
            round(1e3 * (_RANGES.y[1] - _RANGES.y[0]) / 2, 9),
            high=150.0,
        ),
        Parameter(
            "placement_yaw_deg",
            "the bar turned within ± this about the vertical [deg]",
            (_RANGES.yaw_deg[1] - _RANGES.yaw_deg[0]) / 2,
            high=90.0,
        ),
        Parameter("detector", "which detector finds the holes", "classical", choices=DETECTORS),
        Parameter(
            "ktc_stiffness",
            "the KTC's translational stiffness Ks while teaching [N/m]: a point that changes "
            "a KTC gain teaches its own demonstration (scene 0, person 100) and uses its skill",
            _KTC.stiffness[0],
            high=1e5,
            open_low=True,
        ),
        Parameter(
            "ktc_accommodation",
            "the KTC's translational accommodation Ka while teaching [m/(N·s)] (as ktc_stiffness)",
            _KTC.accommodation[0],
            high=1.0,
            open_low=True,
        ),
    )
}


def parameter(name: str) -> Parameter:
    """The parameter `name`, or InvalidInputError listing the known ones."""
    if name not in PARAMETERS:
        raise InvalidInputError(
            f"no sweep parameter {name!r}; the parameters are {', '.join(PARAMETERS)}"
        )
    return PARAMETERS[name]


@dataclass(frozen=True)
class Range:
    """A range [low, high] a random search draws a number from, uniformly."""

    low: float
    high: float


Values = tuple[float | str, ...] | Range


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep varies and how many trials each point runs.

    Parameters
    ----------
    parameters : dict
        Name → the values (a tuple; a grid crosses them) or a `Range` (random search only).
    trials : int
        Trials per point (scene seeds FIRST_SEED to FIRST_SEED + trials − 1 at every point).
    random : int, optional
        Random search: this many points, each parameter drawn from its values or its range
        (None: the grid).
    seed : int
        The random search's seed.

    Raises
    ------
    InvalidInputError
        For an unknown parameter, a value out of its range, no parameters, fewer than one
        trial, or a range in a grid.
    """

    parameters: dict[str, Values]
    trials: int
    random: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.parameters:
            raise InvalidInputError("a sweep needs at least one parameter")
        if self.trials < 1:
            raise InvalidInputError(f"trials must be ≥ 1, got {self.trials}")
        if self.random is not None and self.random < 1:
            raise InvalidInputError(f"random must be ≥ 1 point, got {self.random}")
        checked: dict[str, Values] = {}
        for name, values in self.parameters.items():
            p = parameter(name)
            if isinstance(values, Range):
                if self.random is None:
                    raise InvalidInputError(
                        f"{name}: a range ({values.low:g}:{values.high:g}) is for a random "
                        "search (--random N); a grid takes a list of values"
                    )
                if p.choices:
                    raise InvalidInputError(f"{name} takes names, not a range")
                low, high = p.check(values.low), p.check(values.high)
                if low > high:  # type: ignore[operator]
                    raise InvalidInputError(f"{name}: the range's low end is above its high end")
                checked[name] = Range(float(low), float(high))
            else:
                if not values:
                    raise InvalidInputError(f"{name} has no values")
                checked[name] = tuple(p.check(v) for v in values)
        object.__setattr__(self, "parameters", checked)

    def points(self) -> list[dict[str, float | str]]:
        """The points, each parameter's value by name: the grid in the order given (the first
        parameter slowest), or the random search's draws."""
        names = list(self.parameters)
        if self.random is None:
            grid = [self.parameters[n] for n in names]
            return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid)]
        rng = np.random.default_rng(self.seed)
        points = []
        for _ in range(self.random):
            point: dict[str, float | str] = {}
            for name in names:
                values = self.parameters[name]
                if isinstance(values, Range):
                    point[name] = float(rng.uniform(values.low, values.high))
                else:
                    point[name] = values[int(rng.integers(len(values)))]
            points.append(point)
        return points

    def seeds(self) -> list[int]:
        """The scene seeds every point runs."""
        return list(range(FIRST_SEED, FIRST_SEED + self.trials))

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON (a range as {"low", "high"})."""
        return {
            "parameters": {
                name: {"low": v.low, "high": v.high} if isinstance(v, Range) else list(v)
                for name, v in self.parameters.items()
            },
            "trials": self.trials,
            "random": self.random,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> SweepSpec:
        """A spec from its JSON or TOML form: ``parameters`` (name → a list of values, or
        {"low": a, "high": b}), ``trials``, and optionally ``random`` and ``seed``.

        Raises
        ------
        InvalidInputError
            If a field is missing or bad.
        """
        unknown = set(document) - {"parameters", "trials", "random", "seed"}
        if unknown:
            raise InvalidInputError(f"unknown fields in the sweep spec: {sorted(unknown)}")
        try:
            given = document["parameters"]
            trials = document["trials"]
        except KeyError as error:
            raise InvalidInputError(f"the sweep spec needs {error}") from None
        if not isinstance(given, dict):
            raise InvalidInputError("the spec's parameters must be a table of name → values")
        parameters: dict[str, Values] = {}
        for name, values in given.items():
            if isinstance(values, dict):
                if set(values) != {"low", "high"}:
                    raise InvalidInputError(f"{name}: a range is {{low, high}}, got {values}")
                parameters[name] = Range(values["low"], values["high"])
            elif isinstance(values, list):
                parameters[name] = tuple(values)
            else:
                parameters[name] = (values,)
        for key in ("trials", "random", "seed"):
            value = document.get(key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)):
                raise InvalidInputError(f"the spec's {key} must be an integer, got {value!r}")
        return cls(parameters, trials, document.get("random"), document.get("seed", 0))


def parse_param(text: str) -> tuple[str, Values]:
    """``name=v1,v2,...`` (values) or ``name=low:high`` (a range, for a random search)."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not values.strip():
        raise InvalidInputError(f"a parameter is NAME=V1,V2,... or NAME=LOW:HIGH, got {text!r}")
    p = parameter(name)
    if ":" in values and not p.choices:
        low, _, high = values.partition(":")
        return name, Range(p.check(low.strip()), p.check(high.strip()))  # type: ignore[arg-type]
    return name, tuple(v.strip() for v in values.split(","))


def load_spec(path: Path) -> SweepSpec:
    """A spec from a TOML (.toml) or JSON file (`SweepSpec.from_dict`)."""
    import tomllib

    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise InvalidInputError(f"cannot read the sweep spec {path}: {error}") from error
    try:
        document = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as error:
        raise FileFormatError(f"{path} is not a valid sweep spec: {error}") from error
    if not isinstance(document, dict):
        raise FileFormatError(f"{path} must hold a table (object)")
    return SweepSpec.from_dict(document)


def _value(point: dict[str, Any], name: str) -> Any:
    return point.get(name, PARAMETERS[name].default)


#: The skills taught in this process for points that change a KTC gain, by (Ks, Ka).
_TAUGHT: dict[tuple[float, float], tuple[Skill, float]] = {}


def _taught_skill(stiffness: float, accommodation: float) -> tuple[Skill, float]:
    """The skill of a demonstration taught with the KTC's translational Ks [N/m] and Ka
    [m/(N·s)] (scene 0, person 100; once per process), and its duration [s].

    Raises
    ------
    HrcaError
        If that demonstration did not end inserted.
    """
    key = (stiffness, accommodation)
    if key not in _TAUGHT:
        gains = replace(
            _KTC,
            stiffness=(stiffness,) * 3 + tuple(_KTC.stiffness[3:]),
            accommodation=(accommodation,) * 3 + tuple(_KTC.accommodation[3:]),
        )
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "demo.h5"
            run = teach_in_twin(0, 100, path, gains=gains)
            if not run.inserted:
                raise HrcaError(
                    f"teaching with Ks {stiffness:g} N/m, Ka {accommodation:g} m/(N·s) did not "
                    f"end inserted (stop: {run.stop})"
                )
            skill = Skill.from_demonstration(read_demonstration(path))
        _TAUGHT[key] = (skill, run.duration)
    return _TAUGHT[key]


def sweep_trial(skill: Skill, detector: Detector, item: tuple) -> dict[str, Any]:
    """One trial of a point: (point index, the point's values, scene seed) → its row."""
    index, point, seed = item
    teaching = {}
    if {"ktc_stiffness", "ktc_accommodation"} & set(point):
        skill, duration = _taught_skill(
            float(_value(point, "ktc_stiffness")), float(_value(point, "ktc_accommodation"))
        )
        teaching = {"teaching_time_s": duration}
    settings = replace(
        _TASK,
        stiffness=(
            (float(_value(point, "insertion_stiffness_xy")),) * 2
            + (float(_value(point, "insertion_stiffness_z")),)
            + (float(_value(point, "insertion_stiffness_rot")),) * 3
        ),
        search=SEARCHES[_value(point, "search")],
    )
    ranges = None  # the default placement ranges, unless a point changes them
    if {"placement_x_mm", "placement_y_mm", "placement_yaw_deg"} & set(point):
        x, y = sum(_RANGES.x) / 2, sum(_RANGES.y) / 2
        dx, dy = 1e-3 * _value(point, "placement_x_mm"), 1e-3 * _value(point, "placement_y_mm")
        yaw = _value(point, "placement_yaw_deg")
        ranges = replace(_RANGES, x=(x - dx, x + dx), y=(y - dy, y + dy), yaw_deg=(-yaw, yaw))
    run = miscalibrated_run(
        skill,
        worker_detector(_value(point, "detector")),
        seed,
        _value(point, "calibration_error_mm"),
        _value(point, "calibration_error_deg"),
        _value(point, "clearance_mm"),
        settings,
        ranges,
    )
    return (
        {"point": index, "seed": seed, "hole": run.outcome.hole}
        | outcome_row(run)
        | {"final_error_mm": None if run.final_error is None else 1e3 * run.final_error}
        | teaching
    )


@dataclass(frozen=True)
class SweepProgress:
    """Where a sweep is: trials and points done of all, and how many were done before this
    run started (resumed from DIR/trials.jsonl)."""

    trials_done: int
    trials_total: int
    points_done: int
    points_total: int
    resumed: int


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> list[float]:
    """The Wilson score interval of a success rate ([low, high]; 95 % for the default z;
    [0, 1] for no trials)."""
    if trials == 0:
        return [0.0, 1.0]
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return [max(0.0, centre - half), min(1.0, centre + half)]


def _spread(values: list[float | None]) -> dict[str, Any]:
    present = np.array([v for v in values if v is not None], dtype=float)
    if present.size == 0:
        return {"median": None, "p90": None, "n": 0}
    return {
        "median": float(np.median(present)),
        "p90": float(np.percentile(present, 90)),
        "n": int(present.size),
    }


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Trials, successes, the rate with its Wilson 95 % interval, the localisation and final
    errors (median, p90 [mm] over the trials that have one) and the failures by message."""
    successes = sum(bool(r["success"]) for r in rows)
    return {
        "trials": len(rows),
        "successes": successes,
        "success_rate": successes / len(rows) if rows else None,
        "success_ci95": wilson_interval(successes, len(rows)),
        "localization_error_mm": _spread([r["localization_error_mm"] for r in rows]),
        "final_error_mm": _spread([r["final_error_mm"] for r in rows]),
        "failures": dict(Counter(r["message"] for r in rows if not r["success"]).most_common()),
    }


@dataclass
class _TrialLog:
    """DIR/trials.jsonl: one finished trial a line, flushed and synced as it comes."""

    path: Path
    rows: list[dict[str, Any]] = field(default_factory=list)

    def load(self, points: int) -> None:
        """The trials done before; a last line cut short by a crash is dropped."""
        if not self.path.exists():
            return
        lines = self.path.read_text(encoding="utf-8").split("\n")
        complete, last = lines[:-1], lines[-1]
        for number, line in enumerate(complete, 1):
            try:
                row = json.loads(line)
            except json.JSONDecodeError as error:
                raise FileFormatError(f"{self.path}, line {number}: {error}") from error
            if not isinstance(row, dict) or not 0 <= row.get("point", -1) < points:
                raise FileFormatError(f"{self.path}, line {number}: not a trial of this sweep")
            self.rows.append(row)
        if last:  # no newline at its end: written in part; rewrite without it
            self.path.write_text("".join(line + "\n" for line in complete), encoding="utf-8")

    def append(self, row: dict[str, Any]) -> dict[str, Any]:
        """Append `row` durably; returns it as read back (its JSON form)."""
        line = json.dumps(row, allow_nan=False)
        try:
            with self.path.open("a", encoding="utf-8") as file:
                file.write(line + "\n")
                file.flush()
                os.fsync(file.fileno())
        except OSError as error:
            raise write_error(self.path, error) from error
        self.rows.append(json.loads(line))
        return self.rows[-1]


def _skill_digest(skill: Skill) -> str:
    text = json.dumps(skill.to_dict(), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _claim(out_dir: Path, spec: SweepSpec, skill: Skill) -> None:
    """Write DIR/spec.json, or check that the one there is this sweep's."""
    record = {
        "format": SPEC_FORMAT,
        "version": VERSION,
        "spec": spec.to_dict(),
        "first_seed": FIRST_SEED,
        "skill_sha256": _skill_digest(skill),
    }
    path = out_dir / "spec.json"
    if not path.exists():
        if (out_dir / "trials.jsonl").exists():
            raise InvalidInputError(f"{out_dir} holds trials.jsonl but no spec.json")
        write_json(path, record)
        return
    found = read_json(path, SPEC_FORMAT, {VERSION})
    if found != record:
        changed = [k for k in ("spec", "first_seed", "skill_sha256") if found.get(k) != record[k]]
        raise InvalidInputError(
            f"{out_dir} holds a sweep with another {' and '.join(changed)} "
            f"(spec.json: {json.dumps(found.get('spec'))}); to resume it, give the same spec "
            "and skill; for this one, give another --out (or delete that folder to start over)"
        )


def run_sweep(
    skill: Skill,
    spec: SweepSpec,
    out_dir: Path,
    workers: int = 1,
    engine: str = "process",
    address: str | None = None,
    progress: Callable[[SweepProgress], None] | None = None,
    trial: Callable[[Skill, Detector, tuple], dict[str, Any]] = sweep_trial,
) -> dict[str, Any]:
    """Run (or resume) the sweep `spec` with `skill` into `out_dir`.

    Parameters
    ----------
    skill : Skill
        The skill every point uses.
    spec : SweepSpec
        What varies, and the trials per point.
    out_dir : pathlib.Path
        The folder DIR: spec.json, trials.jsonl (each trial as it finishes), and at the end
        results.json, report.md and sweep_<parameter>.png.
    workers, engine, address
        Where the trials run (`hrca.experiments.trials.run_trials`).
    progress : callable, optional
        Called with a `SweepProgress` at the start and after each trial.
    trial : callable
        The trial (module-level; default `sweep_trial`).

    Returns
    -------
    dict
        The results (format ``hrca.sweep``, also DIR/results.json).

    Raises
    ------
    InvalidInputError
        If DIR holds a sweep of another spec or skill.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    _claim(out_dir, spec, skill)
    points, seeds = spec.points(), spec.seeds()
    log = _TrialLog(out_dir / "trials.jsonl")
    log.load(len(points))
    done = {(r["point"], r["seed"]) for r in log.rows}
    todo = [(i, p, s) for i, p in enumerate(points) for s in seeds if (i, s) not in done]
    total = len(points) * len(seeds)

    def points_done() -> int:
        count = Counter(r["point"] for r in log.rows)
        return sum(count[i] == len(seeds) for i in range(len(points)))

    resumed = len(log.rows)
    if progress is not None:
        progress(SweepProgress(resumed, total, points_done(), len(points), resumed))
    default_detector = str(PARAMETERS["detector"].default)
    for row in run_trials(
        trial, todo, skill, default_detector, workers, engine=engine, address=address
    ):
        log.append(row)
        if progress is not None:
            progress(SweepProgress(len(log.rows), total, points_done(), len(points), resumed))
    results = sweep_results(spec, points, log.rows)
    write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(report(results), encoding="utf-8")
    for name in spec.parameters:
        plot(results, name, out_dir / f"sweep_{name}.png")
    return results


def sweep_results(
    spec: SweepSpec, points: list[dict[str, Any]], rows: list[dict[str, Any]]
) -> dict[str, Any]:
    """The table (format ``hrca.sweep``): the spec, and per point its values and summary;
    the trials in point and seed order."""
    rows = sorted(rows, key=lambda r: (r["point"], r["seed"]))
    by_point: dict[int, list[dict[str, Any]]] = {i: [] for i in range(len(points))}
    for row in rows:
        by_point[row["point"]].append(row)
    return {
        "format": FORMAT,
        "version": VERSION,
        "spec": spec.to_dict(),
        "parameters": {
            name: {"help": PARAMETERS[name].help, "default": PARAMETERS[name].default}
            for name in spec.parameters
        },
        "fixed": {n: p.default for n, p in PARAMETERS.items() if n not in spec.parameters},
        "seeds": spec.seeds(),
        "points": [
            {"index": i, "values": point} | summarize(by_point[i]) for i, point in enumerate(points)
        ],
        "per_trial": rows,
    }


def _cell(spread: dict[str, Any]) -> str:
    if spread["median"] is None:
        return "—"
    return f"{spread['median']:.2f} / {spread['p90']:.2f}"


def report(results: dict[str, Any]) -> str:
    """The Markdown report: one row per point."""
    spec, names = results["spec"], list(results["spec"]["parameters"])
    seeds = results["seeds"]
    kind = (
        f"a random search of {spec['random']} points (seed {spec['seed']})"
        if spec["random"]
        else "a grid"
    )
    lines = [
        "# Sweep",
        "",
        f"{kind} over {', '.join(names)}; {spec['trials']} trials per point in the MuJoCo twin, "
        f"the same scene seeds ({seeds[0]}–{seeds[-1]}) at every point, so that points differ "
        "only in the parameters. Success: the task says done and the bolt is in the true hole; "
        "success interval: Wilson 95 %. Errors: median / p90 [mm] over the trials that reached "
        "them. Not varied: " + ", ".join(f"{n} = {v}" for n, v in results["fixed"].items()) + ".",
        "",
        "| " + " | ".join(names) + " | success | 95 % | localisation [mm] | final [mm] | "
        "failures |",
        "|" + "---:|" * len(names) + "---:|---|---:|---:|---|",
    ]
    for point in results["points"]:
        values = [
            f"{point['values'][n]:g}"
            if isinstance(point["values"][n], float)
            else point["values"][n]
            for n in names
        ]
        low, high = point["success_ci95"]
        failures = "; ".join(f"{m} ×{c}" for m, c in point["failures"].items()) or "—"
        lines.append(
            "| "
            + " | ".join(values)
            + f" | {point['successes']}/{point['trials']} | {100 * low:.0f}–{100 * high:.0f} % | "
            f"{_cell(point['localization_error_mm'])} | {_cell(point['final_error_mm'])} | "
            f"{failures} |"
        )
    return "\n".join(lines) + "\n"


def plot(results: dict[str, Any], name: str, path: Path) -> None:
    """Success (with its Wilson interval) and the errors against parameter `name`: the
    trials of all points with the same value pooled (a random search's numbers, nearly all
    different, one point each)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    groups: dict[Any, list[dict[str, Any]]] = {}
    for row in results["per_trial"]:
        value = results["points"][row["point"]]["values"][name]
        groups.setdefault(value, []).append(row)
    values = sorted(groups)
    summaries = [summarize(groups[v]) for v in values]
    numeric = not PARAMETERS[name].choices
    x = np.array(values, dtype=float) if numeric else np.arange(len(values), dtype=float)
    rate = np.array([s["success_rate"] for s in summaries], dtype=float)
    ci = np.array([s["success_ci95"] for s in summaries], dtype=float).reshape(-1, 2)
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    left.errorbar(x, rate, yerr=[rate - ci[:, 0], ci[:, 1] - rate], fmt="o-", capsize=3)
    left.set_ylim(-0.05, 1.05)
    left.set_ylabel("success rate (Wilson 95 %)")
    for key, label in (("localization_error_mm", "localisation"), ("final_error_mm", "final")):
        for stat, style in (("median", "o-"), ("p90", "x--")):
            y = [np.nan if s[key][stat] is None else s[key][stat] for s in summaries]
            right.plot(x, y, style, label=f"{label} {stat}")
    right.set_ylabel("error [mm]")
    right.legend(fontsize=8)
    for axis in (left, right):
        axis.set_xlabel(name)
        if not numeric:
            axis.set_xticks(x, [str(v) for v in values])
    figure.suptitle(f"{sum(len(g) for g in groups.values())} trials against {name}", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)

"""The `hrca` application: the Typer app and its command groups, the console every command
prints to, and what all commands share (options, one error line, warnings as lines)."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.text import Text

from hrca import __version__
from hrca.errors import HrcaError, InvalidInputError
from hrca.validation import float_in

if TYPE_CHECKING:
    from hrca.cell.scene_steps import SceneStepSettings

#: The options every command that can drive the real cell takes.
Backend = Annotated[str, typer.Option(help="sim (the MuJoCo twin) or melfa (the real cell).")]
CellFile = Annotated[Path | None, typer.Option(help="Cell file (TOML) for --backend melfa.")]
Steps = Annotated[
    str,
    typer.Option(
        help="pedal (the worker presses it) or scene (seen by the camera and the F/T sensor; "
        "the pedal still overrides, a hand in the insertion zone stops the robot)."
    ),
]


def scene_steps(steps: str) -> SceneStepSettings | None:
    """The `AssemblySession` option for `--steps`: None for the pedal, the scene signal's
    default settings for the scene; an HrcaError for anything else."""
    from hrca.cell.scene_steps import SceneStepSettings

    if steps not in ("pedal", "scene"):
        raise HrcaError(f"--steps must be pedal or scene, got {steps!r}")
    return SceneStepSettings() if steps == "scene" else None


app = typer.Typer(
    help="hrca: human-robot collaborative assembly by imitation learning and force control.",
    no_args_is_help=True,
    add_completion=False,
)
sim_app = typer.Typer(help="The MuJoCo twin of the cell.", no_args_is_help=True)
app.add_typer(sim_app, name="sim")
experiment_app = typer.Typer(help="The paper's experiments.", no_args_is_help=True)
app.add_typer(experiment_app, name="experiment")
vision_app = typer.Typer(
    help="Hole detector: datasets, training, evaluation.", no_args_is_help=True
)
app.add_typer(vision_app, name="vision")

#: Text goes out as it is, never read as Rich markup (a path like run[abc]/demo.h5, a message
#: naming a [pedal] section); styles come as `Text` spans.
console = Console(markup=False)


def print_error(error: BaseException) -> None:
    """Print one red-labelled error line (not wrapped, so that it stays one line)."""
    console.print(Text.assemble(("error:", "red"), " ", str(error)), soft_wrap=True)


@contextlib.contextmanager
def clean_errors() -> Iterator[None]:
    """Turn hrca's errors and file errors into one red line and exit status 1."""
    try:
        yield
    except (HrcaError, OSError) as error:
        print_error(error)
        raise typer.Exit(1) from error


class _ConsoleLog(logging.Handler):
    """Warnings logged while a command runs, as ``warning: …`` lines on the console (between
    its tables and progress displays, not through them behind Rich's back)."""

    def emit(self, record: logging.LogRecord) -> None:
        label = (f"{record.levelname.lower()}:", "yellow")
        console.print(Text.assemble(label, " ", record.getMessage()), soft_wrap=True)


def checked(check: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """A typer callback running a library check, its InvalidInputError as a usage error."""

    def callback(value: Any) -> Any:
        try:
            return check(value)
        except InvalidInputError as error:
            raise typer.BadParameter(str(error)) from error

    return callback


def live_duration(value: float) -> float:
    from hrca.experiments.tracking import MAX_DURATION

    return float_in("duration [s]", value, 0.0, MAX_DURATION, low_open=True)


def score_threshold(value: float) -> float:
    return float_in("score threshold", value, 0.0, 1.0)


def _version(value: bool) -> None:
    if value:
        console.print(f"hrca {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    context: typer.Context,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """hrca: teach a cobot an insertion once, repeat it wherever the parts are."""
    handler, root = _ConsoleLog(logging.WARNING), logging.getLogger()
    root.addHandler(handler)
    context.call_on_close(lambda: root.removeHandler(handler))

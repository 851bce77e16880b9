"""The cell's calibration, kept beside the cell file (`hrca.cell.calibration`):
``hrca calibrate tool``, ``hrca calibrate camera`` and ``hrca calibration show``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from hrca.cli.app import Backend, CellFile, app, clean_errors, console
from hrca.errors import HrcaError

if TYPE_CHECKING:
    from hrca.cell.calibration import CellCalibration

calibrate_app = typer.Typer(
    help="Measure the cell's calibration and keep it beside the cell file.", no_args_is_help=True
)
app.add_typer(calibrate_app, name="calibrate")
calibration_app = typer.Typer(help="The cell's stored calibration.", no_args_is_help=True)
app.add_typer(calibration_app, name="calibration")

#: The option naming the calibration file where there is no cell file (the twin).
OutFile = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Calibration file to write (JSON); default: beside the cell file, "
        "<stem>.calibration.json. Required with --backend sim.",
    ),
]


def _target(backend: str, config: Path | None, out: Path | None) -> Path:
    """The calibration file a command writes."""
    from hrca.cell.calibration import calibration_path

    if backend not in ("sim", "melfa"):
        raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
    if backend == "melfa" and config is None:
        raise HrcaError("--backend melfa needs --config cell.toml")
    if out is not None:
        return out
    if config is None:
        raise HrcaError("--backend sim has no cell file: give the file to write with --out")
    return calibration_path(config)


def _stored(path: Path) -> CellCalibration:
    from hrca.cell.calibration import CellCalibration

    return CellCalibration.load(path) if path.exists() else CellCalibration()


@calibrate_app.command("tool")
def calibrate_tool_command(
    backend: Backend = "melfa",
    config: CellFile = None,
    out: OutFile = None,
    poses: Annotated[int, typer.Option(min=3, max=24, help="Static poses (≥ 3).")] = 6,
    angle_deg: Annotated[
        float,
        typer.Option(min=5.0, max=45.0, help="How far the tool turns at each pose [°]."),
    ] = 25.0,
    settle: Annotated[
        float, typer.Option(min=0.1, max=10.0, help="Hold at each pose before reading [s].")
    ] = 1.0,
    seed: Annotated[int, typer.Option(min=0, help="Scene and sensor-noise seed (twin).")] = 0,
    yes: Annotated[bool, typer.Option("--yes", help="Move the real robot without asking.")] = False,
) -> None:
    """Measure the tool's load (mass, centre of mass) and the sensor's bias: the robot turns
    the tool slowly about its own point to N static poses near where it is, the wrench is
    averaged at each and fitted; written to the calibration file with the poses and the
    wrenches."""
    from hrca.cell.calibration import CellFileStamp, calibrate_tool, cell_tool_id

    with clean_errors():
        target = _target(backend, config, out)
        stored = _stored(target)
        angle = math.radians(angle_deg)
        if backend == "melfa":
            from hrca.cell.config import load_cell_config
            from hrca.cell.devices import build_devices

            assert config is not None
            cell = load_cell_config(config)
            tool_id, stamp = cell_tool_id(cell), CellFileStamp.of(config)
            if not yes:
                typer.confirm(
                    f"The robot will turn the tool by {angle_deg:g}° about its point to {poses} "
                    "poses near where it is, slowly. Keep clear, hand on the stop. Go?",
                    abort=True,
                )
            devices = build_devices(cell, only_arm=True)  # nothing else is needed
            with devices, console.status(f"calibrating the tool load at {poses} poses"):
                tool, bias = calibrate_tool(
                    devices, tool_id, stamp, cell.safety, poses, angle, settle
                )
        else:
            from hrca.cell.twin.devices import twin_devices
            from hrca.control.admittance import SafetyLimits
            from hrca.sim.cell import SimCell

            twin = SimCell.from_seed(seed)
            devices = twin_devices(twin, seed, camera=False)
            with devices, console.status(f"calibrating the twin's tool load at {poses} poses"):
                twin.advance(0.1)
                tool, bias = calibrate_tool(
                    devices, ("twin", "twin"), None, SafetyLimits(), poses, angle, settle
                )
        stored.with_(tool=tool, bias=bias).save(target)
    com = ", ".join(f"{1e3 * c:.1f}" for c in tool.centre_of_mass)
    console.print(
        f"Tool load: {tool.mass:.3f} kg, centre of mass ({com}) mm (sensor frame); "
        f"fit residual {tool.rms_force:.3f} N, {tool.rms_torque:.4f} N·m rms over "
        f"{len(tool.T_base_tool)} poses. Tool {tool.tool_id!r} (by {tool.tool_id_source})."
    )
    console.print(f"Written to {target}")
    if backend == "melfa" and config is not None:
        from hrca.cell.config import load_cell_config

        if load_cell_config(config).tool is not None:
            console.print(
                f"Note: {config} gives [tool] mass_kg, which sessions use (the cell file wins); "
                "remove mass_kg and centre_of_mass_m there to use the measured load."
            )


@calibrate_app.command("camera")
def calibrate_camera_command(
    config: Annotated[Path, typer.Option(help="Cell file (TOML).")],
    images: Annotated[
        Path | None,
        typer.Option(
            help="Folder of ChArUco views with views.json (docs/real-cell.md): solve the "
            "extrinsics from them. Without it the cell file's T_base_camera is recorded."
        ),
    ] = None,
    out: OutFile = None,
) -> None:
    """Record the camera's extrinsics T_base_camera: solved from a folder of ChArUco images,
    or (without --images) the cell file's own, with method "cell file"."""
    from hrca.cell.calibration import calibration_path, camera_from_cell_file
    from hrca.cell.config import load_cell_config

    with clean_errors():
        target = out or calibration_path(config)
        stored = _stored(target)
        if images is not None:
            from hrca.cell.camera_calibration import camera_from_images

            with console.status(f"solving the extrinsics from {images}"):
                camera = camera_from_images(images, config)
        else:
            camera = camera_from_cell_file(load_cell_config(config))
        stored.with_(camera=camera).save(target)
    p = 1e3 * camera.T_base_camera.position
    q = ", ".join(f"{v:.5f}" for v in camera.T_base_camera.quaternion)
    console.print(
        f"T_base_camera ({camera.method}): position ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm, "
        f"quaternion (w, x, y, z) ({q})"
    )
    for name, value in camera.residual.items():
        console.print(f"  {name}: {value:.4g}")
    console.print(f"Written to {target}")


def _age(seconds: float) -> str:
    """An age in the largest unit that fits (s, min, h, days)."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= size:
            return f"{seconds / size:.1f} {unit}"
    return f"{seconds:.0f} s"


@calibration_app.command("show")
def calibration_show(
    config: CellFile = None,
    file: Annotated[
        Path | None, typer.Option(help="Calibration file (default: beside --config's).")
    ] = None,
) -> None:
    """Print what the calibration file holds, with the age of each part."""
    from hrca.cell.calibration import CellCalibration, age_seconds, calibration_path

    with clean_errors():
        if file is None and config is None:
            raise HrcaError("give --config cell.toml (or --file FILE.calibration.json)")
        path = file if file is not None else calibration_path(Path(str(config)))
        if not path.exists():
            raise HrcaError(f"no calibration file {path}: run `hrca calibrate tool` first")
        calibration = CellCalibration.load(path)
    table = Table(title=f"Calibration {path}")
    for column in ("part", "measured", "age", "value"):
        table.add_column(column, overflow="fold")
    if calibration.tool is not None:
        t = calibration.tool
        com = ", ".join(f"{1e3 * c:.1f}" for c in t.centre_of_mass)
        value = (
            f"{t.mass:.3f} kg, centre of mass ({com}) mm; {len(t.T_base_tool)} poses, residual "
            f"{t.rms_force:.3f} N, {t.rms_torque:.4f} N·m; tool {t.tool_id!r} ({t.tool_id_source})"
        )
        table.add_row("tool", t.measured, _age(age_seconds(t.measured)), value)
    if calibration.bias is not None:
        b = calibration.bias
        value = "force " + ", ".join(f"{v:.3f}" for v in b.bias[:3]) + " N; torque "
        value += ", ".join(f"{v:.4f}" for v in b.bias[3:]) + " N·m"
        table.add_row("bias", b.measured, _age(age_seconds(b.measured)), value)
    if calibration.camera is not None:
        c = calibration.camera
        p = 1e3 * c.T_base_camera.position
        value = f"{c.method}: position ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) mm"
        value += "".join(f"; {name} {v:.4g}" for name, v in c.residual.items())
        if c.views:
            value += f"; {len(c.views)} views"
        table.add_row("camera", c.measured, _age(age_seconds(c.measured)), value)
    console.print(table)

"""The command that opens rerun records (`hrca.cell.rerun_record`) in rerun's viewer: view.

A folder means the .rrd files in it and in its sub-folders one level down: a run folder's
run.rrd (``hrca assemble --out DIR --rerun DIR/run.rrd``), or a demo folder's teaching.rrd
and run_N/run.rrd (``hrca demo --rerun``), all in one viewer, one recording each. With a
display ($DISPLAY or $WAYLAND_DISPLAY) the native viewer opens (with --web: the web viewer, in
the browser); without one rerun serves its web viewer on 127.0.0.1 and the command prints the
address to open (e.g. through an SSH tunnel of both ports).
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated
from urllib.parse import quote

import typer

from hrca.cli.app import app, clean_errors, console
from hrca.errors import FileFormatError, HrcaError

#: The first bytes of a .rrd file (then the format's version digit).
RRD_MAGIC = b"RRF"
#: The address rerun's servers listen on: this machine only.
BIND = "127.0.0.1"


def rrd_files(path: Path) -> list[Path]:
    """The records `path` names: itself if it is a file, else the .rrd files in the folder,
    then those in its sub-folders one level down (numbers in order: run_2 before run_10).

    Raises
    ------
    HrcaError
        If nothing is at `path`, or a folder holds no .rrd file.
    FileFormatError
        If a file is not a rerun record.
    """
    if not path.exists():
        raise HrcaError(f"{path} does not exist: give a .rrd file or a folder holding one")
    if path.is_dir():
        files = sorted(path.glob("*.rrd"), key=_natural)
        files += sorted(path.glob("*/*.rrd"), key=_natural)
        if not files:
            raise HrcaError(
                f"{path} holds no .rrd file (nor do its sub-folders): record one with "
                "`--rerun FILE.rrd` on hrca assemble or hrca teach, or `hrca demo --rerun`"
            )
    else:
        files = [path]
    for file in files:
        with file.open("rb") as stream:
            start = stream.read(len(RRD_MAGIC) + 1)
        if not (start.startswith(RRD_MAGIC) and start[len(RRD_MAGIC) :].isdigit()):
            raise FileFormatError(f"{file} is not a rerun record (.rrd): it starts with {start!r}")
    return files


def _natural(path: Path) -> list[str | int]:
    """Sort key of `path` with its runs of digits as numbers."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(path))]


def has_display(environ: Mapping[str, str]) -> bool:
    """Whether `environ` names a display for a native window ($DISPLAY, $WAYLAND_DISPLAY)."""
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def web_address(web_port: int, grpc_port: int) -> str:
    """The web viewer's address, connected to rerun's gRPC server on BIND."""
    source = quote(f"rerun+http://{BIND}:{grpc_port}/proxy", safe="")
    return f"http://{BIND}:{web_port}/?url={source}"


def viewer_command(
    files: Sequence[Path],
    display: bool,
    web: bool = False,
    web_port: int = 9090,
    grpc_port: int = 9876,
) -> list[str]:
    """The command line that opens `files` with the installed rerun-sdk, its servers bound to
    BIND, the gRPC server on `grpc_port`: the native viewer where there is a `display`; with
    `web` the web viewer on `web_port`, opened in the browser where there is a display, only
    served without one (the address to open: `web_address`)."""
    command = [sys.executable, "-m", "rerun", "--bind", BIND, "--port", str(grpc_port)]
    if web or not display:
        command += ["--web-viewer" if display else "--serve-web"]
        command += ["--web-viewer-port", str(web_port)]
    return command + [str(file) for file in files]


@app.command()
def view(
    path: Annotated[Path, typer.Argument(help="A .rrd file, or a folder holding .rrd files.")],
    web: Annotated[
        bool, typer.Option(help="The web viewer even where there is a display.")
    ] = False,
    web_port: Annotated[int, typer.Option(min=1, max=65535, help="Web viewer's port.")] = 9090,
    grpc_port: Annotated[
        int, typer.Option(min=1, max=65535, help="Port of rerun's gRPC server.")
    ] = 9876,
) -> None:
    """Open rerun records (`--rerun` of hrca assemble, teach, demo) in rerun's viewer; a
    folder opens every .rrd in it and one level down."""
    with clean_errors():
        files = rrd_files(path)
        if importlib.util.find_spec("rerun") is None:
            raise HrcaError("viewing a record needs rerun-sdk: install hrca[rerun]")
        display = has_display(os.environ)
        command = viewer_command(files, display, web, web_port, grpc_port)
        shown = ", ".join(str(file) for file in files)
        if web or not display:
            console.print(f"Serving {shown}; open {web_address(web_port, grpc_port)}")
            console.print("Ctrl-C stops the viewer.")
        else:
            console.print(f"Opening {shown}")
        try:
            viewer = subprocess.run(command, check=False)
        except KeyboardInterrupt:
            console.print("Viewer stopped.")
            return
    if viewer.returncode != 0:
        raise typer.Exit(viewer.returncode)

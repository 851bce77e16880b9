"""`hrca twin-server`: the MuJoCo twin serving the real cell's wire protocols on loopback
(`hrca.cell.twin.protocol_server`), so that ``hrca teach|assemble --backend melfa`` runs the
real drivers against it."""

from __future__ import annotations

import enum
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from hrca.cli.app import app, clean_errors, console


class PersonMode(enum.Enum):
    """What the twin's scripted person does (`hrca.cell.twin.scripted_person.Mode`)."""

    teach = "teach"
    assemble = "assemble"


@app.command("twin-server")
def twin_server(
    config: Annotated[
        Path, typer.Option(help="Cell file (TOML) the drivers read, e.g. configs/twin-cell.toml.")
    ],
    seed: Annotated[
        int, typer.Option(min=0, help="Scene (bar placement), noise and the person's draws.")
    ] = 0,
    mode: Annotated[
        PersonMode, typer.Option(help="What the scripted person does: teach or assemble.")
    ] = PersonMode.assemble,
) -> None:
    """Serve the twin's robot (Mxt), F/T sensor (RDT), camera (a RealSense recording) and pedal
    (input events) on 127.0.0.1 from a cell file, until interrupted (Ctrl-C)."""
    from hrca.cell.config import load_cell_config
    from hrca.cell.twin.protocol_server import ProtocolTwin
    from hrca.cell.twin.scripted_person import Mode

    with clean_errors():
        twin = ProtocolTwin(load_cell_config(config), seed, Mode(mode.value))
        twin.start()
    table = Table(title=f"The twin of scene {seed} serves ({config})")
    for column in ("what", "where", "detail"):
        table.add_column(column, overflow="fold")
    for served in twin.served:
        table.add_row(served.what, served.address, served.detail)
    console.print(table)
    console.print(f"the scripted person will {mode.value}; Ctrl-C stops the server", soft_wrap=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        console.print("stopping")
    finally:
        twin.stop()

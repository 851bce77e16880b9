"""Tables the commands print."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text


def twin_table(title: str, runs) -> Table:
    table = Table(title=title)
    table.caption = "found: hole localisation error; final: tip off the goal; held: bolt moved"
    for column in ("run", "hole", "yaw °", "found mm", "final mm", "held mm", "outcome"):
        table.add_column(column, justify="right")
    for i, run in enumerate(runs):
        out = run.outcome

        def mm(value):
            return "—" if value is None else f"{1000 * value:.3f}"

        table.add_row(
            str(i),
            "—" if out.hole is None else str(out.hole),
            f"{run.bar_yaw_deg:.1f}",
            mm(run.localization_error),
            mm(run.final_error),
            mm(out.hold_displacement),
            Text("done", style="green") if out.success else Text(out.message, style="red"),
        )
    return table

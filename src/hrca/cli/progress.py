"""A session's events as console lines: what the worker must do at each step, messages, safety
stops and how the session ended (control cycles and frames are not printed)."""

from __future__ import annotations

from rich.text import Text

from hrca.cell.events import Event, Message, SafetyStop, SessionEnded, StepChanged
from hrca.cli.app import console

_LEVELS = {"info": "cyan", "warning": "yellow", "error": "red"}


def print_event(event: Event) -> None:
    """Print `event` if it is one a person at the cell reads (subscribe it to a session)."""
    if isinstance(event, StepChanged):
        console.print(Text.assemble((f"[{event.step}]", "bold"), " ", event.prompt))
    elif isinstance(event, Message):
        console.print(
            Text.assemble((f"{event.level}:", _LEVELS.get(event.level, "")), " ", event.text)
        )
    elif isinstance(event, SafetyStop):
        console.print(Text.assemble(("stop:", "red"), " ", event.reason))
    elif isinstance(event, SessionEnded):
        style = "green" if event.success else "red"
        console.print(Text.assemble((f"{event.session}:", style), " ", event.message))

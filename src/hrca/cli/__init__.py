"""The `hrca` command line: the only place that prints, prompts or parses arguments. `app` is
the entry point; each module adds its commands to it."""

from hrca.cli import (  # noqa: F401  (register)
    calibrate,
    cell,
    episodes,
    experiments,
    panel,
    replay,
    sweep,
    tools,
    twin_server,
    view,
    vision,
)
from hrca.cli.app import app

__all__ = ["app"]

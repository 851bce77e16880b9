"""The `hrca` command line: the only place that prints, prompts or parses arguments. `app` is
the entry point; each module adds its commands to it."""

from hrca.cli import cell, experiments, panel, tools, view, vision  # noqa: F401  (register)
from hrca.cli.app import app

__all__ = ["app"]

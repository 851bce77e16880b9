"""`python -m hrca.cli`: the same as the `hrca` command."""

from hrca.cli import app

app()

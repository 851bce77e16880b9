"""The `hrca` command line: the only place that prints, prompts or parses arguments. `app` is
the entry point; each module adds its commands to it.

torch's OpenMP threads wait for work asleep (``OMP_WAIT_POLICY=PASSIVE``, unless the
environment says otherwise; set before any command loads torch): spinning, they take cores
that the twin and the other workers need, and detection on a busy machine took 2–4 times
as long (docs/vision.md, "Speed")."""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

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

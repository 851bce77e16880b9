"""A demonstration episode as one picture: its path, speed, force and torque over time, with
the part a trim keeps shaded and the events marked."""

from __future__ import annotations

import os

import numpy as np

from hrca.assembly.activity import tool_speed
from hrca.episodes.dataset import Trim
from hrca.files import atomic_write
from hrca.recording import Demonstration


def plot_demonstration(
    demo: Demonstration, path: str | os.PathLike, title: str, trim: Trim | None = None
) -> None:
    """Write a PNG of `demo` to `path` (atomically): the tool path in the base frame (3-D),
    the tool speed, the compensated force and torque against time from its first sample;
    the span `trim` keeps shaded, events as vertical lines.

    Raises
    ------
    InvalidInputError, FileWriteError
        If `path` cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    t = demo.times - demo.times[0]
    keep = (
        np.ones(t.size, bool)
        if trim is None
        else (demo.times >= trim.start) & (demo.times <= trim.end)
    )
    figure = plt.figure(figsize=(10, 7))
    space = figure.add_subplot(2, 2, 1, projection="3d")
    p = 1000 * demo.positions
    space.plot(*p.T, color="0.7", lw=0.8, label="recorded")
    space.plot(*p[keep].T, color="C0", lw=1.2, label="kept" if trim else "path")
    space.scatter(*p[0], color="C2", s=12, label="start")
    if demo.hole is not None:
        space.scatter(*(1000 * demo.hole.position), color="C3", marker="x", s=30, label="hole")
    space.set_xlabel("x [mm]")
    space.set_ylabel("y [mm]")
    space.set_zlabel("z [mm]")
    space.legend(fontsize=7)
    axes = [figure.add_subplot(2, 2, k) for k in (2, 3, 4)]
    axes[0].plot(t, 1000 * tool_speed(demo.times, demo.positions), "k", lw=0.7)
    axes[0].set_ylabel("tool speed [mm/s]")
    for k, name in enumerate(("fx", "fy", "fz")):
        axes[1].plot(t, demo.wrench_control[:, k], lw=0.7, label=name)
    axes[1].plot(t, np.linalg.norm(demo.wrench_control[:, :3], axis=1), "k", lw=0.9, label="|f|")
    axes[1].set_ylabel("force [N] (compensated)")
    for k, name in enumerate(("tx", "ty", "tz")):
        axes[2].plot(t, demo.wrench_control[:, 3 + k], lw=0.7, label=name)
    axes[2].set_ylabel("torque [N·m] (compensated)")
    for axis in axes:
        axis.set_xlabel("time [s]")
        if trim is not None:
            axis.axvspan(
                trim.start - demo.times[0], trim.end - demo.times[0], color="C0", alpha=0.1
            )
        for time, _ in demo.events:
            axis.axvline(time - demo.times[0], color="C3", lw=0.6, ls=":")
    axes[1].legend(fontsize=7, ncol=4)
    axes[2].legend(fontsize=7, ncol=3)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    with atomic_write(path) as temporary:
        figure.savefig(temporary, dpi=100, format="png")
    plt.close(figure)

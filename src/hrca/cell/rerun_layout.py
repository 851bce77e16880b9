"""The layout of a rerun record of a session (`hrca.cell.rerun_record`): where each thing is
(entity paths), how the file opens (the default blueprint), the one timeline, and the two
conversions at rerun's boundary: the import of the optional rerun-sdk and the quaternion
order.

Frames: ``world`` is the robot base frame (z up, SI units). Quaternions are (w, x, y, z) in
hrca and (x, y, z, w) in rerun: every quaternion goes through `xyzw`.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import HrcaError

#: The timeline: the cell clock [s] (simulated seconds in the twin, monotonic wall time on
#: the real cell), as a rerun duration.
TIMELINE = "time"

#: The robot base frame.
WORLD = "world"
#: One entity per body of the arm, ``world/robot/<body>`` (its geoms below it, static).
ROBOT = "world/robot"
#: The tool's path: measured (T_base_tool of the robot state) and commanded, one segment per
#: sample.
MEASURED_PATH = "world/tool/measured"
COMMANDED_PATH = "world/tool/commanded"
#: The insertion's planned path (PathPlanned) and the hole it was planned to.
PLAN = "world/plan"
#: The holes found in the latest frame: centres (labels, confidence) and axes (z).
HOLES = "world/holes"
#: The force at the F/T sensor, in the base frame.
WRENCH = "world/wrench"
#: The camera: its pose (T_base_camera), the pinhole under it, the images and the 2-D
#: projections of the holes found, the point cloud from the depth.
CAMERA = "world/camera"
IMAGE = "world/camera/image"
COLOR = "world/camera/image/color"
DEPTH = "world/camera/image/depth"
IMAGE_HOLES = "world/camera/image/holes"
CLOUD = "world/camera/cloud"
#: The twin's ground truth: ``world/truth/<body>`` for the bar, its fixture, the bolt (and
#: the worker's hand where the twin has one) with their geoms, and the true holes in the bar's
#: frame (under the bar, so they move with it).
TRUTH = "world/truth"
TRUTH_HOLES = "world/truth/bar/holes"
#: Time series: force (3) [N] and torque (3) [N·m] in the sensor frame, |F| [N], tool speed
#: [m/s].
FORCE = "plots/force"
TORQUE = "plots/torque"
FORCE_NORM = "plots/force_norm"
SPEED = "plots/tool_speed"
#: Steps, messages, safety stops and the session's end.
LOG = "log"


def import_rerun() -> ModuleType:
    """The rerun-sdk module.

    Raises
    ------
    HrcaError
        If rerun-sdk is not installed.
    """
    try:
        import rerun
    except ImportError as error:
        raise HrcaError(
            "recording to a .rrd file needs rerun-sdk: install hrca[rerun] "
            "(pip install 'hrca[rerun]')"
        ) from error
    return rerun


def xyzw(quaternion: ArrayLike) -> NDArray:
    """hrca's (..., 4) quaternions (w, x, y, z) in rerun's order (x, y, z, w)."""
    return np.asarray(quaternion, dtype=np.float64)[..., [1, 2, 3, 0]]


def blueprint(rerun: ModuleType) -> Any:
    """The default blueprint: the cell in 3-D (all but the depth image; the tool paths from
    the start to the time cursor) with the log under it on the left; on the right the camera
    (colour and depth tabs) over the force, torque and speed plots."""
    rrb = rerun.blueprint
    so_far = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    camera = rrb.Tabs(
        rrb.Spatial2DView(origin=IMAGE, contents=["$origin/**", f"- {DEPTH}"], name="colour"),
        rrb.Spatial2DView(origin=IMAGE, contents=["$origin/**", f"- {COLOR}"], name="depth"),
    )
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin=FORCE, contents=[FORCE, FORCE_NORM], name="force [N]"),
        rrb.TimeSeriesView(origin=TORQUE, name="torque [N·m]"),
        rrb.TimeSeriesView(origin=SPEED, name="tool speed [m/s]"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    origin=WORLD,
                    # The depth image would be drawn as a second cloud in 3-D: left out.
                    contents=["$origin/**", f"- {DEPTH}"],
                    name="cell",
                    overrides={f"/{path}": so_far for path in (MEASURED_PATH, COMMANDED_PATH)},
                ),
                rrb.TextLogView(origin=LOG, name="steps"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(camera, plots, row_shares=[1, 1]),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )

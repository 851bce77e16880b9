"""Headless OpenGL for MuJoCo's renderer: EGL, falling back to OSMesa.

MuJoCo reads MUJOCO_GL when it first creates a context, so `select_backend` must run before
the first renderer; `hrca.sim` calls it on import. A user's own MUJOCO_GL is left alone.
"""

from __future__ import annotations

import ctypes.util
import os


def select_backend() -> str:
    """Set MUJOCO_GL to 'egl' if libEGL is installed, else 'osmesa' if libOSMesa is; return
    the choice (or the user's). Without either, MuJoCo tries GLFW, which needs a display."""
    if "MUJOCO_GL" not in os.environ:
        if ctypes.util.find_library("EGL"):
            os.environ["MUJOCO_GL"] = "egl"
        elif ctypes.util.find_library("OSMesa"):
            os.environ["MUJOCO_GL"] = "osmesa"
            os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return os.environ.get("MUJOCO_GL", "glfw")

"""Headless OpenGL for MuJoCo's renderer: EGL, falling back to OSMesa.

MuJoCo reads MUJOCO_GL when it first creates a context, so `select_backend` must run before
the first renderer; `hrca.sim` calls it on import. A user's own MUJOCO_GL is left alone.

`load_triton_first`: Triton (which torchvision's detectors load) carries an LLVM of its own
that crashes the process when it is loaded after Mesa's software renderer (llvmpipe, whose
LLVM is loaded with the first EGL or OSMesa context); loaded before, both work. The camera
calls it just before it makes its context, so processes that never render do not pay for
it.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import os


def load_triton_first() -> None:
    """Import Triton now, where it is installed, so that a later renderer cannot crash it."""
    with contextlib.suppress(ImportError):
        import triton  # noqa: F401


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

"""Headless OpenGL for MuJoCo's renderer: which backend, and what must be loaded before it.

The backend. MuJoCo binds ``mujoco.GLContext`` to the backend that MUJOCO_GL names when
`mujoco` is first imported (``mujoco.rendering.classic.gl_context`` reads the variable at
import: with mujoco 4.0.1, MUJOCO_GL=egl set after ``import mujoco`` still gives
``mujoco.glfw.GLContext``, which needs a display). So `select_backend` must run before the
first ``import mujoco``; ``hrca.sim`` calls it in its ``__init__``, the one place that runs
before every module of the twin (each of which imports mujoco). A process that imports mujoco
before hrca.sim keeps MuJoCo's default, GLFW (tests/conftest.py imports hrca.sim first for
this reason). A user's own MUJOCO_GL is left alone.

Triton. Triton (which torchvision's detectors load) carries an LLVM of its own, and the
process crashes (SIGSEGV) when Triton is loaded after Mesa's LLVM; loaded before, both work.
Mesa's LLVM arrives with the first context under EGL (llvmpipe, ``swrast_dri.so``), but
already with ``import mujoco`` under OSMesa (``libOSMesa`` links it; both measured with
mujoco 4.0.1, Mesa's LLVM 15 and Triton 3.8). So `load_triton_first` runs in two places: the
camera calls it just before it makes its context (processes that never render do not pay
for it), and `select_backend` calls it when the backend is OSMesa.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import os


def load_triton_first() -> None:
    """Import Triton now, where it is installed, so that a later Mesa context cannot crash it
    (see the module docstring)."""
    with contextlib.suppress(ImportError):
        import triton  # noqa: F401


def select_backend() -> str:
    """Choose MuJoCo's headless OpenGL backend (before mujoco is imported).

    Sets MUJOCO_GL to 'egl' if libEGL is installed, else to 'osmesa' (and PYOPENGL_PLATFORM,
    which PyOpenGL reads when it is first imported) if libOSMesa is; without either MuJoCo
    tries GLFW, which needs a display. A MUJOCO_GL already set is kept. Under OSMesa, Triton
    is loaded now, before ``import mujoco`` brings Mesa's LLVM.

    Returns
    -------
    str
        The backend: MUJOCO_GL as it is now ('glfw' where it is unset).
    """
    if "MUJOCO_GL" not in os.environ:
        if ctypes.util.find_library("EGL"):
            os.environ["MUJOCO_GL"] = "egl"
        elif ctypes.util.find_library("OSMesa"):
            os.environ["MUJOCO_GL"] = "osmesa"
            os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    backend = os.environ.get("MUJOCO_GL", "glfw")
    if backend.lower().strip() == "osmesa":
        load_triton_first()
    return backend

"""The simulated RGB-D camera: a RealSense D435-like view of the cell, rendered by MuJoCo.

`SimRGBDCamera` renders the model's camera ``d435`` at 640 × 480 and returns `RGBDFrame`s
whose depth carries a `DepthNoise` model of a stereo depth camera (`hrca.sim.depth_noise`),
and whose extras hold the ground truth: ``"segmentation"`` (H, W) int32 geom ids (-1 where
no geom is seen) and ``"depth_true"`` (H, W) float32 noise-free depth [m] (0 where nothing
is seen). Its `SemanticLabels` (`hrca.sim.labels`) say what each geom id is ("table", "bar",
"hole0", ...).

Image conventions (the same as OpenCV and the RealSense SDK, `hrca.devices.CameraIntrinsics`):
pixel (u, v) is column u, row v, row 0 at the top; integer coordinates are pixel *centres*,
so pixel (0, 0) covers [-0.5, 0.5]². MuJoCo renders a symmetric frustum of vertical field of
view ``fovy`` over the whole viewport, so the optical axis passes through the centre of the
image, between the middle pixels: ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``, and ``fx = fy
= (H / 2) / tan(fovy / 2)`` (square pixels; `camera_intrinsics`). tests/sim/test_camera.py
checks this against MuJoCo's ray caster, which a half-pixel shift fails.

Frames: MuJoCo's camera frame has x right, y up and looks along −z; `RGBDFrame.T_base_camera`
is the *optical* frame (x right, y down, z forward), i.e. the MuJoCo frame turned by π about
its x axis. Depth is the z coordinate of the seen point in the optical frame (not the length
of the ray), as a RealSense reports it.

Rendering: one OpenGL context per camera (created by `connect`, or by the first `capture`;
kept for the process's next camera when this one closes), on the headless backend (EGL, else
OSMesa) that `hrca.sim.gl` chose when hrca.sim was imported, and two passes per frame: a lit
colour pass, whose depth buffer gives the depth, and a flat pass with one colour per geom for
the segmentation (skipped with ``segmentation=False``). This is what `mujoco.Renderer` does,
with its depth conversion, but without its third pass (it renders colour, depth and
segmentation separately). On 2 CPU cores with llvmpipe a 640 × 480 frame takes ≈ 40 ms with
segmentation and noise, ≈ 28 ms without either one, and ≈ 15 ms for colour and perfect depth
(mujoco.Renderer: ≈ 54 ms for all).

Sites (the markers of the tool centre point, the sensor frame and the spring target) are not
drawn: a real camera does not see them.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import threading
import weakref

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics, RGBDCamera, RGBDFrame
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import DepthNoise
from hrca.sim.gl import load_triton_first
from hrca.sim.labels import semantic_labels
from hrca.sim.model import IMAGE_HEIGHT, IMAGE_WIDTH

log = logging.getLogger(__name__)

#: Name of the camera in the cell's model.
CAMERA_NAME = "d435"

#: MuJoCo camera frame (x right, y up, looking along −z) → optical frame (x right, y down,
#: z forward): a half turn about x.
_MUJOCO_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


def camera_intrinsics(model: mujoco.MjModel, camera: str = CAMERA_NAME) -> CameraIntrinsics:
    """Pinhole intrinsics of MuJoCo's rendering of a camera of the model (see the module
    docstring for the conventions).

    Parameters
    ----------
    model : mujoco.MjModel
        The cell's model.
    camera : str
        Name of the camera in the model.

    Returns
    -------
    CameraIntrinsics
        At the image size of `hrca.sim.model` (IMAGE_WIDTH × IMAGE_HEIGHT), no distortion.

    Raises
    ------
    InvalidInputError
        If the model has no such camera.
    DeviceError
        If the camera is not a perspective camera given by ``fovy``.
    """
    cam = _camera_id(model, camera)
    if model.cam_projection[cam] != mujoco.mjtProjection.mjPROJ_PERSPECTIVE:
        raise DeviceError(f"camera {camera!r} is not a perspective camera")
    if np.any(model.cam_sensorsize[cam] > 0.0):
        raise DeviceError(f"camera {camera!r} uses sensorsize/focal; only fovy is supported")
    width, height = IMAGE_WIDTH, IMAGE_HEIGHT
    focal = 0.5 * height / np.tan(np.radians(model.cam_fovy[cam]) / 2)
    return CameraIntrinsics(width, height, focal, focal, (width - 1) / 2, (height - 1) / 2)


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    """The id of the camera named `camera`; InvalidInputError naming the cameras there are."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        cameras = [model.camera(i).name for i in range(model.ncam)]
        raise InvalidInputError(f"no camera {camera!r} in the model; it has {cameras}")
    return cam


#: OpenGL contexts that no camera uses now, by (thread, width, height), kept for this
#: process's next camera: a new context costs ≈ 0.3 s (≈ 0.1 s of CPU) to its first
#: MjrContext under llvmpipe, a kept one ≈ 20 ms (the twin makes a camera per run).
_IDLE_GL: dict[tuple[int, int, int], list[mujoco.GLContext]] = {}
_IDLE_GL_LOCK = threading.Lock()
#: At most this many idle contexts are kept per thread and size.
_MAX_IDLE_GL = 2


def _free_idle_gl() -> None:
    """Free the kept contexts (at exit: registered with the first one kept, so that it runs
    before the GL backend's own exit handlers, which were registered with the first context;
    left to the process's end, PyOpenGL's teardown of their buffers prints to stdout)."""
    with _IDLE_GL_LOCK:
        idle = [gl for contexts in _IDLE_GL.values() for gl in contexts]
        _IDLE_GL.clear()
    for gl in idle:
        with contextlib.suppress(Exception):  # the GL library may be shutting down
            gl.free()


def _gl_context(width: int, height: int) -> mujoco.GLContext:
    """An OpenGL context of `width` × `height` px for this thread: a kept one, or new."""
    key = (threading.get_ident(), width, height)
    with _IDLE_GL_LOCK:
        idle = _IDLE_GL.get(key)
        if idle:
            return idle.pop()
    return mujoco.GLContext(width, height)


def _free_renderer(
    gl: mujoco.GLContext | None,
    context: mujoco.MjrContext | None,
    size: tuple[int, int] | None = None,
) -> None:
    """Free MuJoCo's renderer; keep its OpenGL context for the next camera of this thread
    (`_gl_context`), or free it too.

    Parameters
    ----------
    gl : mujoco.GLContext or None
        The OpenGL context (None: nothing to free).
    context : mujoco.MjrContext or None
        MuJoCo's renderer in it (None: only the OpenGL context is freed).
    size : (int, int), optional
        The context's width and height [px]: where given and the renderer was freed, the
        context is kept (up to _MAX_IDLE_GL per thread and size), else freed.
    """
    if gl is None:
        return
    keep = False
    try:
        if context is not None:
            gl.make_current()
            context.free()
            keep = size is not None
    finally:
        if keep:
            assert size is not None
            with _IDLE_GL_LOCK:
                if not _IDLE_GL:
                    atexit.unregister(_free_idle_gl)
                    atexit.register(_free_idle_gl)
                idle = _IDLE_GL.setdefault((threading.get_ident(), *size), [])
                keep = len(idle) < _MAX_IDLE_GL
                if keep:
                    idle.append(gl)
        if not keep:
            gl.free()


class SimRGBDCamera(RGBDCamera):
    """The cell's D435, rendered by MuJoCo.

    Parameters
    ----------
    cell : SimCell
        The cell whose current state is rendered (time and poses of `cell.data`, which the
        camera only reads).
    rng : numpy.random.Generator
        Source of the depth noise.
    noise : DepthNoise, optional
        Depth errors; None for perfect depth (as `DepthNoise.none()`).
    segmentation : bool
        Render the ground-truth segmentation into ``extras["segmentation"]`` (a second
        render pass: about a third of the time of a frame).
    calibration_error : Pose, optional
        How far the extrinsic calibration is off: frames report ``T_base_camera`` as the true
        optical frame composed with this error (in the optical frame), as a hand–eye
        calibration that is off would; the image is rendered from the true pose. None: exact.

    Attributes
    ----------
    labels : SemanticLabels
        What each geom id of the segmentation is.
    """

    def __init__(
        self,
        cell: SimCell,
        rng: np.random.Generator,
        noise: DepthNoise | None = None,
        segmentation: bool = True,
        calibration_error: Pose | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(
                f"rng must be a numpy.random.Generator, got {type(rng).__name__}"
            )
        if noise is not None and not isinstance(noise, DepthNoise):
            raise InvalidInputError(f"noise must be a DepthNoise or None, got {noise!r}")
        self.cell = cell
        self.rng = rng
        self.noise = noise
        self.segmentation = bool(segmentation)
        if calibration_error is not None and not isinstance(calibration_error, Pose):
            raise InvalidInputError(
                f"calibration_error must be a Pose or None, got {calibration_error!r}"
            )
        self.calibration_error = calibration_error
        model = cell.model
        self.labels = semantic_labels(model)
        self._camera = _camera_id(model, CAMERA_NAME)
        self._intrinsics = camera_intrinsics(model)
        self._base = model.body("base").id
        self._data = mujoco.MjData(model)  # a private copy: rendering never touches physics
        self._gl: mujoco.GLContext | None = None
        self._context: mujoco.MjrContext | None = None
        self._scene: mujoco.MjvScene | None = None
        self._release: weakref.finalize | None = None
        w, h = self._intrinsics.width, self._intrinsics.height
        self._rect = mujoco.MjrRect(0, 0, w, h)
        self._rgb = np.empty((h, w, 3), dtype=np.uint8)
        self._ids = np.empty((h, w, 3), dtype=np.uint8)
        self._zbuffer = np.empty((h, w), dtype=np.float32)
        self._option = mujoco.MjvOption()
        self._option.sitegroup[:] = 0  # markers, not objects
        self._view = mujoco.MjvCamera()
        self._view.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._view.fixedcamid = self._camera
        # OpenGL's perspective terms in float32 (as glFrustum makes them) for reversed z.
        extent = model.stat.extent
        near = np.float32(model.vis.map.znear * extent)
        far = np.float32(model.vis.map.zfar * extent)
        c = -(far + near) / (far - near)
        d = -(np.float32(2.0) * far * near) / (far - near)
        self._depth_offset = np.float32(-0.5) * c - np.float32(0.5)
        self._depth_scale = np.float32(-0.5) * d

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the colour image and the aligned depth."""
        return self._intrinsics

    @property
    def connected(self) -> bool:
        """Whether the renderer exists."""
        return self._context is not None

    def connect(self) -> None:
        """Create the OpenGL context and MuJoCo's renderer (idempotent).

        Raises
        ------
        DeviceError
            If there is no usable headless OpenGL (see `hrca.sim.gl`), or the model's
            offscreen buffer is smaller than the image.
        """
        if self._context is not None:
            return
        model = self.cell.model
        w, h = self._intrinsics.width, self._intrinsics.height
        if model.vis.global_.offwidth < w or model.vis.global_.offheight < h:
            raise DeviceError(
                f"the model's offscreen buffer is {model.vis.global_.offwidth} × "
                f"{model.vis.global_.offheight} px, the camera needs {w} × {h}"
            )
        # The backend of this context was fixed when mujoco was first imported: MuJoCo binds
        # mujoco.GLContext to MUJOCO_GL then, which `hrca.sim.gl.select_backend` sets when
        # hrca.sim is imported (EGL, else OSMesa); it cannot be chosen here any more.
        # Under EGL, Mesa's LLVM (llvmpipe) loads with the first context: Triton's LLVM must
        # be loaded before it, or loading Triton later crashes the process (hrca.sim.gl).
        load_triton_first()
        gl = context = None
        try:
            gl = _gl_context(w, h)
            gl.make_current()
            context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        except Exception as error:  # the GL backends raise many kinds of errors
            _free_renderer(gl, context)
            backend = getattr(mujoco.GLContext, "__module__", "?")
            raise DeviceError(
                f"cannot create an OpenGL context for rendering ({backend}, MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL')!r}): {error}. Import hrca.sim before mujoco, "
                "so that it can choose EGL or OSMesa"
            ) from error
        # Freed by `close` or when the camera is collected; not at interpreter exit, where the
        # GL library may have shut down already (and a __del__ would find the modules gone):
        # the process's end frees it then.
        self._release = weakref.finalize(self, _free_renderer, gl, context, (w, h))
        self._release.atexit = False
        self._gl, self._context = gl, context
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # 1 near, 0 far
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        log.debug(
            "camera %s connected (%d × %d px, %s)", CAMERA_NAME, w, h, mujoco.GLContext.__module__
        )

    def close(self) -> None:
        """Free the renderer (idempotent); `capture` connects again."""
        if self._release is not None:
            self._release()
        self._release = self._context = self._gl = self._scene = None

    def _calibrated(self, T_base_camera: Pose) -> Pose:
        """What the calibration says of the true optical frame `T_base_camera`."""
        if self.calibration_error is None:
            return T_base_camera
        return T_base_camera @ self.calibration_error

    def T_base_camera(self) -> Pose:
        """The camera's true pose now (ground truth; frames report the calibrated one).

        Returns
        -------
        Pose
            The optical frame (x right, y down, z forward) in the robot base frame.
        """
        self._sync()
        return self._extrinsics()

    def capture(self) -> RGBDFrame:
        """Render the cell as it is now (connecting first if needed).

        Returns
        -------
        RGBDFrame
            colour (H, W, 3) uint8, depth (H, W) float32 [m] (0 = invalid), the intrinsics,
            time = the cell's simulated time [s], T_base_camera (optical frame, as calibrated:
            see `calibration_error`), and extras
            "depth_true" (H, W) float32 [m] (0 = nothing seen) and, unless turned off,
            "segmentation" (H, W) int32 geom ids (-1 = nothing seen; see `labels`).
        """
        scene, context = self._render()
        color = self._rgb[::-1].copy()  # OpenGL's rows run bottom-up
        depth_true = self._linear_depth(self._zbuffer[::-1])
        extras = {"depth_true": depth_true}
        if self.segmentation:
            extras["segmentation"] = self._segment(scene, context)
        if self.noise is None:
            depth = depth_true.copy()
        else:
            depth = self.noise.apply(depth_true, self._intrinsics, self.rng)
        return RGBDFrame(
            color=color,
            depth=depth,
            intrinsics=self._intrinsics,
            time=float(self._data.time),
            T_base_camera=self._calibrated(self._extrinsics()),
            extras=extras,
        )

    def preview(self) -> NDArray:
        """The colour image (H, W, 3) uint8 of the cell as it is now, for a person to watch:
        no depth, no noise (the noise's random stream is not drawn from), no segmentation."""
        self._render()
        return self._rgb[::-1].copy()

    def _render(self) -> tuple[mujoco.MjvScene, mujoco.MjrContext]:
        """Render the cell now into the colour and depth buffers (connecting first if
        needed); returns the scene and context drawn with."""
        self.connect()
        gl, scene, context = self._gl, self._scene, self._context
        if gl is None or scene is None or context is None:  # pragma: no cover - connect raises
            raise DeviceError("the camera's renderer is not connected")
        self._sync()
        gl.make_current()
        mujoco.mjv_updateScene(
            self.cell.model,
            self._data,
            self._option,
            None,
            self._view,
            mujoco.mjtCatBit.mjCAT_ALL,
            scene,
        )
        mujoco.mjr_render(self._rect, scene, context)
        mujoco.mjr_readPixels(self._rgb, self._zbuffer, self._rect, context)
        return scene, context

    def _sync(self) -> None:
        """Copy the cell's state and compute the poses that rendering needs (the cell's own
        poses lag its state by one step after `mj_step`)."""
        model, source, data = self.cell.model, self.cell.data, self._data
        data.time = source.time
        data.qpos[:] = source.qpos
        data.mocap_pos[:] = source.mocap_pos
        data.mocap_quat[:] = source.mocap_quat
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_camlight(model, data)

    def _extrinsics(self) -> Pose:
        """The optical frame in the base frame from the synced private data."""
        data = self._data
        R_world_camera = data.cam_xmat[self._camera].reshape(3, 3) @ _MUJOCO_TO_OPTICAL
        quaternion = np.empty(4)
        mujoco.mju_mat2Quat(quaternion, R_world_camera.ravel())
        T_world_camera = Pose.trusted(data.cam_xpos[self._camera], quaternion)
        T_world_base = Pose.trusted(data.xpos[self._base], data.xquat[self._base])
        return T_world_base.inverse() @ T_world_camera

    def _linear_depth(self, zbuffer: NDArray) -> NDArray:
        """Depth [m] along the optical axis from the reversed-z buffer d ∈ [0, 1] (1 at the
        near plane n, 0 at the far plane f; 0 where nothing was drawn): z = D / (d + C) with
        C = n / (f - n) and D = f n / (f - n), in float32 as OpenGL's projection matrix is
        (as mujoco.Renderer does; within 0.1 µm of MuJoCo's ray caster)."""
        depth = self._depth_scale / (zbuffer + self._depth_offset)
        depth[zbuffer <= 0.0] = 0.0
        return depth

    def _segment(self, scene: mujoco.MjvScene, context: mujoco.MjrContext) -> NDArray:
        """Geom ids (H, W) int32 from a flat pass with one colour per scene geom (-1: none)."""
        flags = scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        try:
            mujoco.mjr_render(self._rect, scene, context)
            mujoco.mjr_readPixels(self._ids, None, self._rect, context)
        finally:
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
            flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        # Colour k + 1 (r + 256 g + 65536 b) is scene geom k; 0 is the background.
        lookup = np.full(max(256, scene.ngeom + 1), -1, dtype=np.int32)
        for k in range(scene.ngeom):
            geom = scene.geoms[k]
            if geom.segid >= 0 and geom.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[geom.segid + 1] = geom.objid
        ids = self._ids[::-1]
        if scene.ngeom < 255:
            return lookup[ids[..., 0]]
        code = ids[..., 0].astype(np.int32)
        code |= ids[..., 1].astype(np.int32) << 8
        code |= ids[..., 2].astype(np.int32) << 16
        np.clip(code, 0, scene.ngeom, out=code)
        return lookup[code]

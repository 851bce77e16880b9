"""The simulated RGB-D camera: a RealSense D435-like view of the cell, rendered by MuJoCo.

`SimRGBDCamera` renders the model's camera ``d435`` at 640 × 480 and returns `RGBDFrame`s
whose depth carries a `DepthNoise` model of a stereo depth camera, and whose extras hold the
ground truth: ``"segmentation"`` (H, W) int32 geom ids (-1 where no geom is seen) and
``"depth_true"`` (H, W) float32 noise-free depth [m] (0 where nothing is seen).
`semantic_labels` maps geom ids to what they are ("table", "bar", "hole0", ...).

Image conventions (the same as OpenCV and the RealSense SDK): pixel (u, v) is column u,
row v, row 0 at the top; integer coordinates are pixel *centres*, so pixel (0, 0) covers
[-0.5, 0.5]². MuJoCo renders a symmetric frustum of vertical field of view ``fovy`` over the
whole viewport, so the optical axis passes through the centre of the image, between the
middle pixels: ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``, and ``fx = fy = (H / 2) /
tan(fovy / 2)`` (square pixels). tests/sim/test_camera.py checks this against MuJoCo's ray
caster, which a half-pixel shift fails.

Frames: MuJoCo's camera frame has x right, y up and looks along −z; `RGBDFrame.T_base_camera`
is the *optical* frame (x right, y down, z forward), i.e. the MuJoCo frame turned by π about
its x axis. Depth is the z coordinate of the seen point in the optical frame (not the length
of the ray), as a RealSense reports it.

Rendering: one OpenGL context per camera (created by `connect`, or by the first `capture`),
and two passes per frame: a lit colour pass, whose depth buffer gives the depth, and a flat
pass with one colour per geom for the segmentation (skipped with ``segmentation=False``).
This is what `mujoco.Renderer` does, with its depth conversion, but without its third pass
(it renders colour, depth and segmentation separately). On 2 CPU cores with llvmpipe a
640 × 480 frame takes ≈ 40 ms with segmentation and noise, ≈ 28 ms without either one, and
≈ 15 ms for colour and perfect depth (mujoco.Renderer: ≈ 54 ms for all). Sites (the markers
of the tool centre point, the sensor frame and the spring target) are not drawn: a real
camera does not see them.
"""

from __future__ import annotations

import functools
import logging
import os
import re
import weakref
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics, RGBDCamera, RGBDFrame
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell
from hrca.sim.gl import load_triton_first
from hrca.sim.model import IMAGE_HEIGHT, IMAGE_WIDTH

log = logging.getLogger(__name__)

#: Name of the camera in the cell's model.
CAMERA_NAME = "d435"
#: Depth unit of a D435 (and of the 16-bit depth PNGs hrca writes) [m].
DEPTH_UNIT = 0.001

#: MuJoCo camera frame (x right, y up, looking along −z) → optical frame (x right, y down,
#: z forward): a half turn about x.
_MUJOCO_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class DepthNoise:
    """A stereo depth camera's errors, modelled after an Intel RealSense D435 at close range.

    The axial noise is an approximation from Intel's depth-error model (Grunnet-Jepsen et
    al., "Best-known methods for tuning Intel RealSense D400 depth cameras for best
    performance", Intel white paper): the RMS depth error of a stereo pair is
    ``z² · s / (f · b)`` with subpixel disparity error s ≈ 0.08 px, baseline b = 50 mm and
    depth focal length f = (width / 2) / tan(87° / 2) ≈ 450 px at 848 × 480 and ≈ 670 px at
    1280 × 720, i.e. σ(z) ≈ 0.0036 m⁻¹ · z² and ≈ 0.0024 m⁻¹ · z²: 0.6–0.9 mm at 0.5 m. The
    default c = 0.003 m⁻¹ lies between. Pixels are independent here (a real D435's error is
    spatially correlated and depends on texture and the projector).

    Parameters
    ----------
    axial_coefficient : float
        c in σ(z) = c · z² [1/m] (σ and z in m); 0.003 gives σ = 0.75 mm at 0.5 m.
    quantization : float
        Depth unit [m]: reported depths are whole multiples of it (0: none). A D435 reports
        16-bit depth in 1 mm units by default.
    max_incidence_deg : float
        Pixels that see their surface at a steeper angle [deg] (between the view ray and the
        surface normal, estimated from the gradient of the true depth) are invalid (90: none).
    edge_jump : float
        A pixel whose true depth is more than this [m] behind a 4-neighbour's is invalid:
        the band beside a foreground edge where a stereo camera finds no match or gives
        flying pixels between the two surfaces. The foreground side keeps its depth (inf:
        none).
    dropout : float
        Fraction of pixels dropped at random (speckle where the stereo match fails).
    min_depth, max_depth : float
        Working range [m]; depth outside it is invalid (a D435's minimum is ≈ 0.1–0.3 m,
        depending on the resolution; max_depth may be inf).

    Raises
    ------
    InvalidInputError
        If a parameter is NaN or out of its range.
    """

    axial_coefficient: float = 0.003
    quantization: float = DEPTH_UNIT
    max_incidence_deg: float = 75.0
    edge_jump: float = 0.008
    dropout: float = 0.002
    min_depth: float = 0.1
    max_depth: float = 10.0

    def __post_init__(self) -> None:
        ranges = {
            "axial_coefficient": (0.0 <= self.axial_coefficient < np.inf, "a finite c ≥ 0"),
            "quantization": (0.0 <= self.quantization < np.inf, "a finite unit ≥ 0"),
            "max_incidence_deg": (0.0 < self.max_incidence_deg <= 90.0, "in (0, 90]"),
            "edge_jump": (self.edge_jump > 0.0, "> 0 (inf: off)"),
            "dropout": (0.0 <= self.dropout < 1.0, "in [0, 1)"),
            "min_depth": (0.0 <= self.min_depth < np.inf, "a finite depth ≥ 0"),
            "max_depth": (self.max_depth > self.min_depth, "> min_depth"),
        }
        for name, (ok, expected) in ranges.items():
            if not ok:  # NaN fails every comparison
                raise InvalidInputError(
                    f"DepthNoise.{name} must be {expected}, got {getattr(self, name)!r}"
                )

    @classmethod
    def none(cls) -> DepthNoise:
        """Perfect depth: no noise, no quantisation, nothing invalid but what is not seen."""
        return cls(
            axial_coefficient=0.0,
            quantization=0.0,
            max_incidence_deg=90.0,
            edge_jump=np.inf,
            dropout=0.0,
            min_depth=0.0,
            max_depth=np.inf,
        )

    def to_dict(self) -> dict[str, float | None]:
        """The parameters as a JSON-ready dict (SI units; inf written as None)."""
        return {
            name: (None if np.isinf(value) else float(value))
            for name, value in asdict(self).items()
        }

    def sigma(self, depth: NDArray | float) -> NDArray:
        """Standard deviation [m] of the axial noise at `depth` [m] (before quantisation)."""
        return self.axial_coefficient * np.square(depth)

    def invalid(self, depth_true: NDArray, intrinsics: CameraIntrinsics) -> NDArray:
        """Where the camera reports no depth for noise-free `depth_true` (H, W) [m] (0 = not
        seen): (H, W) bool, from the view angle, depth edges and the working range."""
        z = np.asarray(depth_true, dtype=np.float32)
        invalid = (z <= self.min_depth) | (z > self.max_depth)
        if self.max_incidence_deg < 90.0:
            invalid |= _steep(z, intrinsics, self.max_incidence_deg)
        if np.isfinite(self.edge_jump):
            invalid |= _behind_edge(z, self.edge_jump)
        return invalid

    def apply(
        self, depth_true: NDArray, intrinsics: CameraIntrinsics, rng: np.random.Generator
    ) -> NDArray:
        """Measured depth (H, W) float32 [m], 0 where invalid, from noise-free `depth_true`
        (H, W) [m] (0 where nothing is seen); random draws from `rng`."""
        z = np.asarray(depth_true, dtype=np.float32)
        invalid = self.invalid(z, intrinsics)
        if self.dropout > 0.0:
            # Binomially many pixels at random places (a rare repeat drops one pixel less).
            count = rng.binomial(z.size, self.dropout)
            invalid.reshape(-1)[rng.integers(0, z.size, count)] = True
        if self.axial_coefficient > 0.0:
            measured = rng.standard_normal(z.shape, dtype=np.float32)
            measured *= np.square(z)
            measured *= np.float32(self.axial_coefficient)
            measured += z
        else:
            measured = z.copy()
        if self.quantization > 0.0:
            measured *= np.float32(1.0 / self.quantization)
            np.rint(measured, out=measured)
            measured *= np.float32(self.quantization)
        invalid |= measured <= 0.0
        measured[invalid] = 0.0
        return measured


#: The default depth errors: a D435 at close range (see `DepthNoise`).
D435_NOISE = DepthNoise()


def _steep(z: NDArray, intrinsics: CameraIntrinsics, max_incidence_deg: float) -> NDArray:
    """Pixels seeing their surface at more than `max_incidence_deg` from its normal.

    With the view ray q = (a, b, 1) = ((u - cx)/fx, (v - cy)/fy, 1) and p = z q, the normal of
    the surface p(u, v) is ∂p/∂u × ∂p/∂v ∝ n = (-fx z_u, -fy z_v, a fx z_u + b fy z_v + z),
    and n·q = z, so cos θ = z / (|n| |q|). z_u, z_v are one-sided differences towards the
    neighbour of closer depth, so that a pixel at the edge of a surface sees its own slope.
    """
    a, b, ray2 = _ray_grid(intrinsics, z.shape)
    gu, gv = _slopes(z)
    gu *= np.float32(intrinsics.fx)
    gv *= np.float32(intrinsics.fy)
    nz = a * gu
    nz += b * gv
    nz += z
    np.square(gu, out=gu)
    np.square(gv, out=gv)
    np.square(nz, out=nz)
    nz += gu
    nz += gv  # |n|²
    nz *= ray2
    nz *= np.float32(np.cos(np.radians(max_incidence_deg)) ** 2)
    return np.square(z) < nz


def _slopes(z: NDArray) -> tuple[NDArray, NDArray]:
    """Derivatives (z_u, z_v) of z (H, W) per pixel along columns and rows: of the two
    one-sided differences, the smaller (one-sided at the borders)."""
    du = z[:, 1:] - z[:, :-1]
    z_u = np.empty_like(z)
    z_u[:, 0], z_u[:, -1] = du[:, 0], du[:, -1]
    z_u[:, 1:-1] = du[:, 1:]
    size = np.abs(du)
    np.copyto(z_u[:, 1:-1], du[:, :-1], where=size[:, :-1] < size[:, 1:])
    dv = z[1:] - z[:-1]
    z_v = np.empty_like(z)
    z_v[0], z_v[-1] = dv[0], dv[-1]
    z_v[1:-1] = dv[1:]
    size = np.abs(dv)
    np.copyto(z_v[1:-1], dv[:-1], where=size[:-1] < size[1:])
    return z_u, z_v


@functools.lru_cache(maxsize=4)
def _ray_grid(intrinsics: CameraIntrinsics, shape: tuple[int, int]) -> tuple[NDArray, ...]:
    """a, b and |q|² = a² + b² + 1 (H, W) float32 of the view rays q = (a, b, 1) of every
    pixel (`CameraIntrinsics.rays`)."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    rays = intrinsics.rays(cols, rows).astype(np.float32)
    a, b = rays[..., 0], rays[..., 1]
    ray2 = a * a + b * b + np.float32(1.0)
    for array in (a, b, ray2):
        array.setflags(write=False)
    return a, b, ray2


def _behind_edge(z: NDArray, jump: float) -> NDArray:
    """Pixels more than `jump` [m] behind a 4-neighbour (pixels that see nothing, z = 0, count
    as infinitely far: the seen pixels beside them keep their depth)."""
    far = np.where(z > 0.0, z, np.float32(np.inf))
    behind = np.zeros(z.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        step = far[:, 1:] - far[:, :-1]  # right minus left
        behind[:, 1:] |= step > jump
        behind[:, :-1] |= step < -jump
        step = far[1:, :] - far[:-1, :]  # lower minus upper
        behind[1:, :] |= step > jump
        behind[:-1, :] |= step < -jump
    return behind


@dataclass(frozen=True)
class SemanticLabels:
    """What each geom of the cell is.

    Attributes
    ----------
    names : tuple of str
        Label of each label id: 0 "background" (nothing seen), then "table", "bar" (all of
        the bar but its hole walls), "hole0" … (the ring of boxes that forms each hole's
        wall), "fixture" (the stationary gripper), "peg" (the bolt), "gripper" (F/T sensor,
        gripper and fingers), "arm" (base and links), "other".
    geom_label : (ngeom,) int array
        Label id of each geom id.
    """

    names: tuple[str, ...]
    geom_label: NDArray

    def id(self, name: str) -> int:
        """The label id of `name`; raises InvalidInputError naming the labels there are."""
        if name not in self.names:
            raise InvalidInputError(f"no label {name!r}; the labels are {list(self.names)}")
        return self.names.index(name)

    def geoms(self, *names: str) -> NDArray:
        """Geom ids (N,) carrying any of the labels `names`."""
        return np.flatnonzero(np.isin(self.geom_label, [self.id(n) for n in names]))

    def image(self, segmentation: NDArray) -> NDArray:
        """Label ids (H, W) uint8 of a geom-id image (H, W) (-1 = background → 0)."""
        lookup = np.concatenate(([0], self.geom_label)).astype(np.uint8)
        return lookup[np.asarray(segmentation) + 1]

    def by_geom(self) -> dict[int, str]:
        """{geom id: label name} for every geom."""
        return {g: self.names[k] for g, k in enumerate(self.geom_label.tolist())}


_HOLE = re.compile(r"hole(\d+)_")
_HOLE_WALL = re.compile(r"hole(\d+)_ring\d+")
_ARM_BODY = re.compile(r"base|link\d+")


def semantic_labels(model: mujoco.MjModel) -> SemanticLabels:
    """The labels of the cell's geoms, from their names (see `hrca.sim.model`) and, for the
    unnamed arm links, their bodies."""
    names = [model.geom(g).name for g in range(model.ngeom)]
    holes = sorted({int(m.group(1)) for n in names if (m := _HOLE.match(n))})
    table = ("background", "table", "bar", *(f"hole{i}" for i in holes))
    table += ("fixture", "peg", "gripper", "arm", "other")
    index = {name: k for k, name in enumerate(table)}
    labels = np.empty(model.ngeom, dtype=np.int32)
    for g, name in enumerate(names):
        body = model.body(model.geom_bodyid[g]).name
        if name == "table":
            label = "table"
        elif wall := _HOLE_WALL.fullmatch(name):
            label = f"hole{int(wall.group(1))}"
        elif name.startswith("bar_block") or _HOLE.match(name):
            label = "bar"
        elif name.startswith("fixture_"):
            label = "fixture"
        elif name in ("peg", "peg_tip", "peg_collar"):
            label = "peg"
        elif name in ("gripper", "ft_sensor") or name.startswith("finger_"):
            label = "gripper"
        elif _ARM_BODY.fullmatch(body):
            label = "arm"
        else:
            label = "other"
        labels[g] = index[label]
    labels.setflags(write=False)
    return SemanticLabels(table, labels)


def camera_intrinsics(model: mujoco.MjModel, camera: str = CAMERA_NAME) -> CameraIntrinsics:
    """Pinhole intrinsics of MuJoCo's rendering of `camera` at the model's offscreen size
    (see the module docstring for the conventions)."""
    cam = _camera_id(model, camera)
    if model.cam_projection[cam] != mujoco.mjtProjection.mjPROJ_PERSPECTIVE:
        raise DeviceError(f"camera {camera!r} is not a perspective camera")
    if np.any(model.cam_sensorsize[cam] > 0.0):
        raise DeviceError(f"camera {camera!r} uses sensorsize/focal; only fovy is supported")
    width, height = IMAGE_WIDTH, IMAGE_HEIGHT
    focal = 0.5 * height / np.tan(np.radians(model.cam_fovy[cam]) / 2)
    return CameraIntrinsics(width, height, focal, focal, (width - 1) / 2, (height - 1) / 2)


def _camera_id(model: mujoco.MjModel, camera: str) -> int:
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        cameras = [model.camera(i).name for i in range(model.ncam)]
        raise InvalidInputError(f"no camera {camera!r} in the model; it has {cameras}")
    return cam


def _free_renderer(gl: mujoco.GLContext | None, context: mujoco.MjrContext | None) -> None:
    """Free MuJoCo's renderer `context` and its OpenGL context `gl` (either may be None)."""
    if gl is None:
        return
    try:
        if context is not None:
            gl.make_current()
            context.free()
    finally:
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
        load_triton_first()  # before Mesa's llvmpipe loads with the first context
        gl = context = None
        try:
            gl = mujoco.GLContext(w, h)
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
        self._release = weakref.finalize(self, _free_renderer, gl, context)
        self._release.atexit = False
        self._gl, self._context = gl, context
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # 1 near, 0 far
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        log.debug("camera %s connected (%d × %d px)", CAMERA_NAME, w, h)

    def close(self) -> None:
        """Free the renderer (idempotent); `capture` connects again."""
        if self._release is not None:
            self._release()
        self._release = self._context = self._gl = self._scene = None

    def T_base_camera(self) -> Pose:
        """The optical frame (x right, y down, z forward) in the robot base frame, now."""
        self._sync()
        return self._extrinsics()

    def capture(self) -> RGBDFrame:
        """Render the cell as it is now (connecting first if needed).

        Returns
        -------
        RGBDFrame
            colour (H, W, 3) uint8, depth (H, W) float32 [m] (0 = invalid), the intrinsics,
            time = the cell's simulated time [s], T_base_camera (optical frame), and extras
            "depth_true" (H, W) float32 [m] (0 = nothing seen) and, unless turned off,
            "segmentation" (H, W) int32 geom ids (-1 = nothing seen; see `labels`).
        """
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
            T_base_camera=self._extrinsics(),
            extras=extras,
        )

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

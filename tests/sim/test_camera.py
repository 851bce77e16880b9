"""The simulated RGB-D camera: geometry of the rendered depth, the noise model, determinism,
and `hrca sim view`. Each scene is rendered once (module fixtures)."""

import ctypes.util
import gc
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from hrca.cli import app
from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.sim.camera import SimRGBDCamera, camera_intrinsics
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE, DepthNoise
from hrca.sim.labels import semantic_labels
from hrca.sim.model import CAMERA_POSITION, CAMERA_TARGET, FOCAL_PX
from hrca.sim.view import FORMAT, export_view

MM = 1e-3


@pytest.fixture(scope="module")
def cell():
    return SimCell.from_seed(0)


@pytest.fixture(scope="module")
def camera(cell):
    with SimRGBDCamera(cell, np.random.default_rng(11), D435_NOISE) as camera:
        yield camera


@pytest.fixture(scope="module")
def frame(camera):
    return camera.capture()


@pytest.fixture(scope="module")
def top(cell, camera, frame):
    """Pixels whose ray hits the bar's top face inside its outline, away from the holes and
    not hidden: (rows, cols) and the deprojected noise-free points in the bar frame."""
    bar = cell.scene.bar
    T_bar_camera = cell.scene.T_base_bar.inverse() @ frame.T_base_camera
    h, w = frame.depth.shape
    k = frame.intrinsics
    rays = np.stack(
        np.broadcast_arrays(
            ((np.arange(w) - k.cx) / k.fx)[None, :], ((np.arange(h) - k.cy) / k.fy)[:, None], 1.0
        ),
        axis=-1,
    )
    origin = T_bar_camera.position
    directions = rays @ T_bar_camera.rotation_matrix.T
    hit = origin - directions * (origin[2] / directions[..., 2])[..., None]
    inside = (np.abs(hit[..., 0]) < bar.length / 2 - 0.5 * MM) & (
        np.abs(hit[..., 1]) < bar.width / 2 - 0.5 * MM
    )
    for x in bar.hole_offsets():
        inside &= np.hypot(hit[..., 0] - x, hit[..., 1]) > bar.hole_radius + 0.5 * MM
    bar_labels = [n for n in camera.labels.names if n == "bar" or n.startswith("hole")]
    seen = np.isin(frame.extras["segmentation"], camera.labels.geoms(*bar_labels))
    rows, cols = np.nonzero(inside & seen)
    p_camera = k.deproject_image(frame.extras["depth_true"])[rows, cols]
    return rows, cols, T_bar_camera.transform(p_camera)


def test_intrinsics_are_those_of_the_model(frame):
    k = frame.intrinsics
    assert (k.width, k.height) == (640, 480)
    assert k.fx == pytest.approx(FOCAL_PX, abs=1e-3)
    assert k.fy == k.fx
    assert (k.cx, k.cy) == (319.5, 239.5)
    assert frame.color.shape == (480, 640, 3)
    assert frame.color.dtype == np.uint8
    assert frame.depth.shape == (480, 640)
    assert frame.depth.dtype == np.float32
    assert frame.extras["segmentation"].dtype == np.int32


def test_extrinsics_are_the_optical_frame_of_the_model_camera(frame):
    T = frame.T_base_camera
    np.testing.assert_allclose(T.position, CAMERA_POSITION, atol=1e-9)
    forward = (CAMERA_TARGET - CAMERA_POSITION) / np.linalg.norm(CAMERA_TARGET - CAMERA_POSITION)
    R = T.rotation_matrix
    np.testing.assert_allclose(R[:, 2], forward, atol=1e-9)  # z forward
    assert R[2, 1] < -0.5  # image down is mostly world down
    assert abs(R[2, 0]) < 1e-9  # x right, level


def test_principal_point_is_where_mujocos_ray_caster_puts_it(cell, frame):
    """Rays through the pixel centres, cast by MuJoCo, meet the rendered depth: fitting the
    error to the depth slopes finds no principal-point offset (a half-pixel convention error
    would show as 0.5 px)."""
    import mujoco  # here, after hrca.sim has chosen the headless OpenGL backend

    z = frame.extras["depth_true"].astype(np.float64)
    z_v, z_u = np.gradient(z)
    curvature = np.zeros_like(z, dtype=bool)
    curvature[1:-1, 1:-1] = (np.abs(z[1:-1, 2:] - 2 * z[1:-1, 1:-1] + z[1:-1, :-2]) < 2e-5) & (
        np.abs(z[2:, 1:-1] - 2 * z[1:-1, 1:-1] + z[:-2, 1:-1]) < 2e-5
    )
    planar = curvature & (z > 0)
    rng = np.random.default_rng(0)
    picks = []
    for mask in (planar & (np.abs(z_u) > 3e-5), planar):  # slopes along u, then anywhere
        rows, cols = np.nonzero(mask)
        assert rows.size > 100
        chosen = rng.choice(rows.size, 300, replace=False)
        picks.append((rows[chosen], cols[chosen]))
    rows = np.concatenate([p[0] for p in picks])
    cols = np.concatenate([p[1] for p in picks])
    k, T = frame.intrinsics, frame.T_base_camera
    rays = np.column_stack(((cols - k.cx) / k.fx, (rows - k.cy) / k.fy, np.ones(rows.size)))
    geom = np.zeros(1, dtype=np.int32)
    cast = np.array(
        [
            mujoco.mj_ray(cell.model, cell.data, T.position, ray, None, 1, -1, geom)
            for ray in rays @ T.rotation_matrix.T
        ]
    )
    error = cast - z[rows, cols]  # the ray direction has unit z: x is the depth
    assert np.max(np.abs(error)) < 1e-6
    slopes = np.column_stack((z_u[rows, cols], z_v[rows, cols]))
    offset, *_ = np.linalg.lstsq(slopes, error, rcond=None)
    assert np.all(np.abs(offset) < 0.01)  # [px]
    assert np.median(np.abs(0.5 * slopes[:, 1])) > 1e-4  # what half a pixel would cost [m]


def test_bar_top_deprojects_onto_the_ground_truth_plane(cell, top):
    _, _, p_bar = top
    assert len(p_bar) > 2000
    assert np.max(np.abs(p_bar[:, 2])) <= 1 * MM  # the requirement
    assert np.max(np.abs(p_bar[:, 2])) <= 0.01 * MM  # what it is: float32 depth
    bar = cell.scene.bar
    assert np.all(np.abs(p_bar[:, 0]) <= bar.length / 2)
    assert np.all(np.abs(p_bar[:, 1]) <= bar.width / 2)


def test_bar_top_pixels_lie_inside_the_outline_and_outside_the_holes(cell, camera, frame):
    """Every bar pixel whose depth puts it on the top plane is on the top face."""
    bar = cell.scene.bar
    labels = [n for n in camera.labels.names if n == "bar" or n.startswith("hole")]
    rows, cols = np.nonzero(np.isin(frame.extras["segmentation"], camera.labels.geoms(*labels)))
    p_camera = frame.intrinsics.deproject_image(frame.extras["depth_true"])[rows, cols]
    p_bar = (cell.scene.T_base_bar.inverse() @ frame.T_base_camera).transform(p_camera)
    on_top = p_bar[np.abs(p_bar[:, 2]) < 0.2 * MM]
    assert len(on_top) > 3000
    tolerance = 1 * MM
    assert np.max(on_top[:, 0]) == pytest.approx(bar.length / 2, abs=tolerance)
    assert np.max(np.abs(on_top[:, 0])) <= bar.length / 2 + tolerance
    assert np.max(on_top[:, 1]) == pytest.approx(bar.width / 2, abs=tolerance)
    assert np.min(on_top[:, 1]) == pytest.approx(-bar.width / 2, abs=tolerance)
    for x in bar.hole_offsets():
        assert np.min(np.hypot(on_top[:, 0] - x, on_top[:, 1])) >= bar.hole_radius - 0.5 * MM


def test_hole_centres_project_into_their_rings(cell, frame):
    """Each ground-truth hole centre projects to the centroid of its ring's top faces in the
    segmentation image, and that pixel looks into the hole."""
    model = cell.model
    T_camera_base = frame.T_base_camera.inverse()
    T_bar_camera = cell.scene.T_base_bar.inverse() @ frame.T_base_camera
    points = frame.intrinsics.deproject_image(frame.extras["depth_true"])
    z_bar = T_bar_camera.transform(points)[..., 2]
    for i, T_base_hole in enumerate(cell.scene.hole_poses()):
        ring = [g for g in range(model.ngeom) if model.geom(g).name.startswith(f"hole{i}_ring")]
        rows, cols = np.nonzero(
            np.isin(frame.extras["segmentation"], ring) & (np.abs(z_bar) < 0.2 * MM)
        )
        assert rows.size > 100
        u, v = frame.intrinsics.project(T_camera_base.transform(T_base_hole.position))
        assert np.hypot(u - cols.mean(), v - rows.mean()) < 1.0  # [px]
        assert z_bar[round(v), round(u)] < -1 * MM  # inside the hole, below the top face


def test_noise_sigma_matches_the_model(camera, frame, top):
    rows, cols, _ = top
    true = frame.extras["depth_true"][rows, cols].astype(np.float64)
    measured = frame.depth[rows, cols].astype(np.float64)
    valid = measured > 0
    assert valid.mean() > 0.95
    error = measured[valid] - true[valid]
    noise = camera.noise
    expected = np.sqrt(np.mean(noise.sigma(true[valid]) ** 2) + noise.quantization**2 / 12)
    assert 0.5 * MM < noise.sigma(0.5) < 1 * MM  # a D435 at half a metre
    assert np.std(error) == pytest.approx(expected, rel=0.2)
    assert abs(np.mean(error)) < 0.1 * MM


def test_depth_is_whole_millimetres(frame):
    millimetres = frame.depth.astype(np.float64) / MM
    np.testing.assert_allclose(millimetres, np.round(millimetres), atol=1e-3)


def test_depth_edges_are_invalid_on_the_far_side(camera, frame):
    labels = camera.labels.image(frame.extras["segmentation"])
    bar = np.isin(labels, [camera.labels.id("bar"), camera.labels.id("hole1")])
    table = labels == camera.labels.id("table")
    near_bar = np.zeros_like(bar)
    near_bar[1:] |= bar[:-1]
    near_bar[:-1] |= bar[1:]
    near_bar[:, 1:] |= bar[:, :-1]
    near_bar[:, :-1] |= bar[:, 1:]
    beside = table & near_bar  # table pixels touching the bar: 0.1 m behind it
    assert beside.sum() > 300
    assert np.all(frame.depth[beside] == 0)
    near_table = np.zeros_like(table)
    near_table[1:] |= table[:-1]
    near_table[:-1] |= table[1:]
    rim = bar & near_table  # the bar's own edge pixels keep their depth
    assert rim.sum() > 300
    assert np.mean(frame.depth[rim] > 0) > 0.9
    invalid = frame.depth == 0
    assert 0.001 < invalid.mean() < 0.05


def test_steep_surfaces_are_invalid():
    k = CameraIntrinsics(64, 48, 615.0, 615.0, 31.5, 23.5)
    a = ((np.arange(64) - k.cx) / k.fx)[None, :]
    b = ((np.arange(48) - k.cy) / k.fy)[:, None]
    noise = DepthNoise(dropout=0.0)
    for angle, expect_invalid in ((60.0, False), (72.0, False), (78.0, True), (85.0, True)):
        theta = np.radians(angle)  # plane through (0, 0, 0.5) with its normal turned by θ
        depth = (0.5 * np.cos(theta) / (np.sin(theta) * b + np.cos(theta) + 0 * a)).astype(
            np.float32
        )
        assert np.all(noise.invalid(depth, k) == expect_invalid), angle


def test_perfect_depth_options(frame):
    true = frame.extras["depth_true"]
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(DepthNoise.none().apply(true, frame.intrinsics, rng), true)
    assert DepthNoise.none().to_dict()["edge_jump"] is None


@pytest.mark.parametrize(
    "bad",
    [
        {"dropout": 1.0},
        {"axial_coefficient": -0.001},
        {"edge_jump": 0.0},
        {"max_incidence_deg": float("nan")},
        {"min_depth": 1.0, "max_depth": 0.5},
    ],
)
def test_bad_noise_parameters_are_refused(bad):
    with pytest.raises(InvalidInputError, match="DepthNoise"):
        DepthNoise(**bad)


def test_every_geom_has_a_label(cell):
    labels = semantic_labels(cell.model)
    assert "other" not in set(labels.by_geom().values())
    names = {cell.model.geom(g).name: name for g, name in labels.by_geom().items()}
    assert names["hole2_ring7"] == "hole2"
    assert names["hole0_fill3_+1"] == "bar"
    assert names["bar_block1"] == "bar"
    assert names["fixture_jaw_high"] == "fixture"
    assert names["peg_tip"] == "peg"
    assert names["finger_left"] == "gripper"
    assert names["table"] == "table"
    assert names["base"] == "arm"
    with pytest.raises(InvalidInputError, match="the labels are"):
        labels.id("bolt")


def test_same_seed_same_frame_other_seed_other_bar(camera, frame):
    cell = SimCell.from_seed(0)
    with SimRGBDCamera(cell, np.random.default_rng(11), D435_NOISE) as again:
        repeat = again.capture()
        np.testing.assert_array_equal(repeat.color, frame.color)
        np.testing.assert_array_equal(repeat.depth, frame.depth)
        np.testing.assert_array_equal(repeat.extras["segmentation"], frame.extras["segmentation"])
        # Rendering shows the state after the last step and leaves the physics alone.
        cell.step(5)
        before = cell.data.qpos.copy(), cell.data.geom_xpos.copy(), cell.data.qacc.copy()
        later = again.capture()
        assert later.time == cell.time == pytest.approx(0.005)
        after = cell.data.qpos, cell.data.geom_xpos, cell.data.qacc
        for array, saved in zip(after, before, strict=True):
            np.testing.assert_array_equal(array, saved)
    other = SimRGBDCamera(SimCell.from_seed(1), np.random.default_rng(11), D435_NOISE)
    try:
        different = other.capture()
    finally:
        other.close()
    bar = camera.labels.id("bar")
    mask = camera.labels.image(frame.extras["segmentation"]) == bar
    moved = other.labels.image(different.extras["segmentation"]) == bar
    assert (mask & moved).sum() / (mask | moved).sum() < 0.8
    assert np.mean(np.any(different.color != frame.color, axis=-1)) > 0.5


def test_close_frees_and_capture_reconnects():
    camera = SimRGBDCamera(SimCell.from_seed(2), np.random.default_rng(0), segmentation=False)
    assert not camera.connected
    camera.close()  # idempotent before connecting
    first = camera.capture()
    assert camera.connected
    assert "segmentation" not in first.extras
    np.testing.assert_array_equal(first.depth, first.extras["depth_true"])  # noise=None
    camera.close()
    camera.close()
    assert not camera.connected
    np.testing.assert_array_equal(camera.capture().color, first.color)
    camera.close()


def test_camera_refuses_a_seed_instead_of_a_generator(cell):
    with pytest.raises(InvalidInputError, match="Generator"):
        SimRGBDCamera(cell, 0)


def test_intrinsics_helper_names_the_cameras(cell):
    with pytest.raises(InvalidInputError, match="d435"):
        camera_intrinsics(cell.model, "zed")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    return export_view(3, tmp_path_factory.mktemp("view"))


def test_export_view_writes_images_that_decode_to_the_frame(exported):
    frame = exported.frame
    with Image.open(exported.depth_path) as depth:
        assert depth.mode == "I;16"
        millimetres = np.asarray(depth)
    np.testing.assert_array_equal(millimetres, np.rint(frame.depth / MM).astype(np.uint16))
    assert np.count_nonzero(millimetres) / millimetres.size == pytest.approx(
        exported.valid_fraction
    )
    with Image.open(exported.color_path) as color:
        np.testing.assert_array_equal(np.asarray(color.convert("RGB")), frame.color)
    with Image.open(exported.segmentation_path) as segmentation:
        assert segmentation.mode in ("L", "I;16")
        ids = np.asarray(segmentation)
    np.testing.assert_array_equal(ids, exported.labels.image(frame.extras["segmentation"]))


def test_sim_view_command_writes_the_documented_files(exported, tmp_path):
    runner = CliRunner()
    result = runner.invoke(app, ["sim", "view", "--seed", "3", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "target hole" in result.output
    for name in ("color.png", "depth.png", "segmentation.png", "camera.json"):
        assert (tmp_path / name).is_file()
    assert (tmp_path / "depth.png").read_bytes() == exported.depth_path.read_bytes()
    document = json.loads((tmp_path / "camera.json").read_text())
    assert document["format"] == FORMAT
    assert document["version"] == 1
    assert document["seed"] == 3
    assert document["image"] == {"width": 640, "height": 480}
    k = exported.frame.intrinsics
    for key in ("fx", "fy", "cx", "cy"):
        assert document["intrinsics"][key] == getattr(k, key)
    assert document["depth"]["unit"] == 0.001
    assert document["depth"]["noise"]["axial_coefficient"] == D435_NOISE.axial_coefficient
    T = document["T_base_camera"]
    np.testing.assert_allclose(T["position"], exported.frame.T_base_camera.position)
    np.testing.assert_allclose(T["quaternion_wxyz"], exported.frame.T_base_camera.quaternion)
    holes = exported.scene.hole_poses()
    assert len(document["holes"]) == len(holes)
    for hole, pose in zip(document["holes"], holes, strict=True):
        np.testing.assert_allclose(hole["position"], pose.position)
        np.testing.assert_allclose(hole["quaternion_wxyz"], pose.quaternion)
        assert hole["label"] in document["labels"]
    assert document["target_hole"] == exported.scene.target_hole
    assert document["labels"][0] == "background"
    assert document["labels"] == list(exported.labels.names)


def test_sim_view_into_a_file_fails_cleanly(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = CliRunner().invoke(app, ["sim", "view", "--out", str(blocker)])
    assert result.exit_code == 1
    assert "error:" in result.output


def test_export_view_refuses_a_negative_seed(tmp_path):
    with pytest.raises(InvalidInputError, match="seed"):
        export_view(-1, tmp_path)


UNCLOSED_AT_EXIT = """
import weakref

import numpy as np

from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell

weakref.finalize(SimCell, print, "a finaliser registered before the renderer's GL")
camera = SimRGBDCamera(SimCell.from_seed(0), np.random.default_rng(0))
camera.capture()
"""


def test_a_camera_is_freed_cleanly_when_collected_closed_or_left_open_at_exit():
    cell = SimCell.from_seed(0)
    camera = SimRGBDCamera(cell, np.random.default_rng(0))
    camera.capture()
    release = camera._release
    del camera
    gc.collect()
    assert not release.alive  # collected: the renderer was freed
    with SimRGBDCamera(cell, np.random.default_rng(0)) as camera:
        camera.capture()
    assert not camera.connected
    camera.close()  # idempotent
    result = subprocess.run(
        [sys.executable, "-c", UNCLOSED_AT_EXIT], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""


def test_hrca_detect_ends_without_a_shutdown_error(tmp_path):
    command = ["detect", "--seed", "4", "--detector", "classical", "--out", str(tmp_path)]
    result = subprocess.run(
        [sys.executable, "-c", "from hrca.cli import app; app()", *command],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "Holes found" in result.stdout
    assert "Exception ignored" not in result.stderr
    assert result.stderr == ""


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    """Run `code` in a fresh interpreter, without the caller's MUJOCO_GL and
    PYOPENGL_PLATFORM, with `env` added."""
    clean = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, env=clean | env
    )


BACKEND_BY_ORDER = """
import os
{first}
{second}
print(os.environ.get("MUJOCO_GL"), mujoco.GLContext.__module__)
"""


@pytest.mark.skipif(
    not (ctypes.util.find_library("EGL") or ctypes.util.find_library("OSMesa")),
    reason="no headless OpenGL",
)
def test_mujoco_fixes_its_gl_backend_when_first_imported():
    """Why hrca.sim chooses the backend on import: MuJoCo binds GLContext to MUJOCO_GL
    when it is imported, so the choice made after `import mujoco` is not used."""
    chosen = _python(BACKEND_BY_ORDER.format(first="import hrca.sim", second="import mujoco"))
    backend, module = chosen.stdout.split()
    assert module == f"mujoco.{backend}", chosen.stderr
    late = _python(BACKEND_BY_ORDER.format(first="import mujoco", second="import hrca.sim"))
    assert late.stdout.split() == [backend, "mujoco.glfw"], late.stderr


@pytest.mark.skipif(
    not (ctypes.util.find_library("EGL") or ctypes.util.find_library("OSMesa")),
    reason="no headless OpenGL",
)
@pytest.mark.parametrize(
    "module",
    ["hrca.cli", "hrca.cell.rerun_bodies", "hrca.cell.station", "hrca.experiments.writing"],
)
def test_no_module_outside_the_twin_loads_mujoco_before_it(module):
    """A module that imports mujoco before hrca.sim has chosen the backend leaves every
    later render on GLFW, which needs a display (the CLI once did, through the panel)."""
    code = f"import sys, {module}\nprint('mujoco' in sys.modules)\nimport hrca.sim, mujoco\n"
    code += 'import os\nprint(os.environ.get("MUJOCO_GL"), mujoco.GLContext.__module__)'
    chosen = _python(code)
    loaded, backend, context = chosen.stdout.split()
    if loaded == "True":  # it loaded mujoco: then with the backend hrca.sim chooses
        assert context == f"mujoco.{backend}", chosen.stderr


RENDER_THEN_TRITON = """
import numpy as np

from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell

with SimRGBDCamera(SimCell.from_seed(0), np.random.default_rng(0)) as camera:
    camera.capture()
import triton
print("ok")
"""


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_triton_loads_after_rendering_on_either_backend(backend):
    """Triton's LLVM crashes a process that loads it after Mesa's: under EGL Mesa's LLVM
    comes with the first context, under OSMesa already with `import mujoco` (hrca.sim.gl)."""
    pytest.importorskip("triton")
    if not ctypes.util.find_library("EGL" if backend == "egl" else "OSMesa"):
        pytest.skip(f"no {backend}")
    result = _python(RENDER_THEN_TRITON, MUJOCO_GL=backend)
    assert result.returncode == 0, (result.returncode, result.stderr[-2000:])
    assert result.stdout.strip() == "ok"


def test_a_preview_is_the_colour_and_draws_nothing_from_the_noise(cell):
    with (
        SimRGBDCamera(cell, np.random.default_rng(5), D435_NOISE) as watched,
        SimRGBDCamera(cell, np.random.default_rng(5), D435_NOISE) as alone,
    ):
        preview = watched.preview()
        frame = watched.capture()
        reference = alone.capture()
    assert preview.shape == (480, 640, 3)
    assert preview.dtype == np.uint8
    np.testing.assert_array_equal(preview, frame.color)  # one renderer, the same scene
    np.testing.assert_array_equal(frame.depth, reference.depth)  # same path: same draws

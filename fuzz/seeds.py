"""The seed corpora of the fuzz targets, made by hrca's own writers (nothing is committed).

``python fuzz/seeds.py [target ...]`` writes ``fuzz/corpus/<target>/seed-<name>`` for the
targets named (default: all). Every seed is a valid input that its reader accepts.
"""

from __future__ import annotations

import base64
import io
import json
import math
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from hrca.assembly.skill import Skill
from hrca.dmp import PoseDMP
from hrca.dmp.synthetic import synthetic_demonstration
from hrca.geometry import Pose
from hrca.hardware.mxt import Command, DataType, MxtBlock, MxtPacket, MxtPose, encode
from hrca.hardware.netft import RDTRecord, encode_record
from hrca.recording import DemonstrationWriter
from hrca.vision.labelme import Annotation, Shape, write_labelme
from hrca.vision.model import ModelConfig, write_model_sidecar

FUZZ_DIR = Path(__file__).resolve().parent
CORPUS_DIR = FUZZ_DIR / "corpus"
REPOSITORY = FUZZ_DIR.parent


def mxt_packet() -> dict[str, bytes]:
    """Commands and replies of each data type (the first byte of a seed picks reply or not)."""
    pose = MxtPose(400.5, -12.25, 300.0, math.pi, 0.25, -1.5, 0.0, 0.0, 7, 3)
    joints = (0.1, -0.2, 1.5, 0.0, 0.5, -3.0, 0.0, 0.0)
    move = MxtPacket(Command.MOVE, DataType.POSE, DataType.FB_POSE, pose, c_count=42)
    reply = MxtPacket(
        Command.MOVE,
        DataType.POSE,
        DataType.FB_POSE,
        pose,
        send_io_type=2,
        bit_top=900,
        io_data=5,
        t_count=3,
        c_count=42,
        blocks=(
            MxtBlock(DataType.FB_JOINT, joints),
            MxtBlock(DataType.FB_PULSE, (1, -2, 3, -4, 5, -6, 0, 0)),
            MxtBlock(DataType.CMD_CURRENT, (10, 20, 30, 40, 50, 60, 0, 0)),
        ),
    )
    joint_move = MxtPacket(Command.MOVE, DataType.JOINT, DataType.FB_JOINT, joints, c_count=7)
    return {
        "null": b"\x00" + encode(MxtPacket()),
        "move-pose": b"\x00" + encode(move),
        "move-joint": b"\x00" + encode(joint_move),
        "end": b"\x00" + encode(MxtPacket(Command.END, c_count=99)),
        "reply": b"\x01" + encode(reply, reply=True),
    }


def rdt_record() -> dict[str, bytes]:
    """Records at rest, loaded and with a status word set."""
    return {
        "rest": encode_record(RDTRecord(1, 1, 0, (0, 0, 0, 0, 0, 0))),
        "loaded": encode_record(RDTRecord(7, 6, 0, (1000, -2000, 30000, -4, 5, -6))),
        "status": encode_record(
            RDTRecord(2**32 - 1, 0, 0x80000000, (2**31 - 1, -(2**31), 0, 0, 0, 0))
        ),
    }


def _demonstration_file(path: Path, samples: int, complete: bool, hole: bool) -> bytes:
    demo = synthetic_demonstration(np.random.default_rng(samples), duration=0.5, n_samples=samples)
    writer = DemonstrationWriter(
        path,
        robot="MELFA RV-5AS-D (sim)",
        controller="ktc",
        gains={"stiffness": np.full(6, 800.0), "accommodation": np.full(6, 0.002), "mass": 1.5},
        T_tool_sensor=Pose([0.0, 0.0, -0.12], [1.0, 0.0, 0.0, 0.0]),
        sensor_frame="ft",
        T_base_hole=Pose([0.5, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0]) if hole else None,
        flush_every=4,
    )
    for k in range(samples):
        tool = Pose(demo.positions[k], demo.quaternions[k])
        wrench = np.sin(np.arange(6.0) + k)
        writer.append(demo.times[k], tool, np.zeros(6) + k * 0.01, wrench, 0.5 * wrench, tool)
        if k == samples // 2:
            writer.event(demo.times[k], "pedal")
    if complete:
        writer.close()
        return path.read_bytes()
    writer.flush()
    data = writer.partial_path.read_bytes()  # as a crash leaves it: never closed
    writer.abandon()
    return data


def demonstration() -> dict[str, bytes]:
    """Small demonstration files (first byte 0: the file's bytes follow) and edit scripts (first
    byte 1: `demonstration_files` edited as the following bytes say)."""
    seeds = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, samples, complete, hole in (
            ("complete", 12, True, True),
            ("no-hole", 5, True, False),
            ("unfinished", 9, False, True),
        ):
            data = _demonstration_file(Path(folder) / f"{name}.h5", samples, complete, hole)
            seeds[f"bytes-{name}"] = b"\x00" + data
    for k in range(4):
        seeds[f"structure-{k}"] = bytes([1, k]) + bytes(range(k, 64, k + 1))
    return seeds


def demonstration_files(folder: Path) -> list[Path]:
    """The base files whose structure the demonstration target edits."""
    paths = []
    for name, samples, complete, hole in (
        ("complete", 12, True, True),
        ("no-hole", 5, True, False),
    ):
        path = folder / f"{name}.h5"
        path.write_bytes(_demonstration_file(path, samples, complete, hole))
        paths.append(path)
    return paths


def skill() -> dict[str, bytes]:
    """Skills learned from synthetic demonstrations (version 2, and one in version 1)."""
    seeds = {}
    for n_basis in (6, 10):
        demo = synthetic_demonstration(np.random.default_rng(n_basis), 1.0, 60)
        dmp = PoseDMP.fit(demo.times, demo.positions, demo.quaternions, n_basis=n_basis)
        learned = Skill(dmp, Pose(demo.positions[-1], demo.quaternions[-1]), {"robot": "sim"})
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "skill.json"
            learned.save(path)
            seeds[f"basis-{n_basis}"] = path.read_bytes()
    document = learned.to_dict()
    document["version"] = 1
    document["T_hole_ee"] = document.pop("T_hole_tool")
    seeds["version-1"] = json.dumps(document).encode()
    return seeds


def cell_file() -> dict[str, bytes]:
    """The documented example cell file, and a minimal cell (robot, F/T sensor, tool)."""
    minimal = b"""version = 1
[robot]
host = "127.0.0.1"
controller = "CR800"
max_step_m = 0.001
max_step_rad = 0.01
max_joint_step_rad = 0.01
max_lost = 5
joint_limits_deg = [[-240, 240], [-148, 148], [-150, 150], [-200, 200], [-120, 120], [-360, 360]]
[force_torque]
kind = "netft"
host = "127.0.0.1"
rate_hz = 500.0
counts_per_force = 1000.0
counts_per_torque = 1000.0
force_range_n = 100.0
torque_range_nm = 4.0
[force_torque.T_tool_sensor]
position_m = [0.0, 0.0, -0.1]
quaternion_wxyz = [1.0, 0.0, 0.0, 0.0]
[tool]
mass_kg = 0.5
centre_of_mass_m = [0.0, 0.0, 0.05]
[ktc]
cutoff_hz = "none"
[safety]
speed = 0.1
"""
    return {
        "example": (REPOSITORY / "configs" / "cell.example.toml").read_bytes(),
        "minimal": minimal,
    }


def labelme() -> dict[str, bytes]:
    """Annotations of each shape type, one with an embedded PNG."""
    png = io.BytesIO()
    Image.fromarray(np.full((6, 8, 3), 200, dtype=np.uint8)).save(png, format="PNG")
    shapes = (
        Shape("hole", np.array([[1.0, 1.0], [4.0, 1.5], [3.0, 4.0]]), "polygon", 0),
        Shape("hole", np.array([[5.0, 3.0], [6.5, 3.0]]), "circle", 1),
        Shape("bar", np.array([[0.0, 0.0], [7.0, 5.0]]), "rectangle"),
    )
    seeds = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, annotation in (
            ("shapes", Annotation("missing.png", 8, 6, shapes)),
            (
                "embedded",
                Annotation(
                    "missing.png", 8, 6, shapes[:1], base64.b64encode(png.getvalue()).decode()
                ),
            ),
            ("empty", Annotation("missing.png", 8, 6)),
        ):
            path = Path(folder) / f"{name}.json"
            write_labelme(path, annotation)
            seeds[name] = path.read_bytes()
    return seeds


def model_sidecar() -> dict[str, bytes]:
    """Sidecars of the light model and of the paper's ResNet-50."""
    seeds = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, config in (("light", ModelConfig()), ("resnet50", ModelConfig.resnet50())):
            path = Path(folder) / f"{name}.safetensors"
            write_model_sidecar(path, config, {"epochs": 3, "loss": 0.25})
            seeds[name] = path.with_suffix(".json").read_bytes()
    return seeds


SEEDS: dict[str, Callable[[], dict[str, bytes]]] = {
    "mxt_packet": mxt_packet,
    "rdt_record": rdt_record,
    "demonstration": demonstration,
    "skill": skill,
    "cell_file": cell_file,
    "labelme": labelme,
    "model_sidecar": model_sidecar,
}


def write_seeds(target: str) -> Path:
    """Write the seeds of `target` into its corpus folder; returns the folder."""
    folder = CORPUS_DIR / target
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in SEEDS[target]().items():
        (folder / f"seed-{name}").write_bytes(data)
    return folder


if __name__ == "__main__":
    for name in sys.argv[1:] or SEEDS:
        print(write_seeds(name))

"""Properties of the readers of untrusted bytes and files (the fuzz targets' contract, in the
suite): encode → decode round trips, and any input gives a value or hrca's documented error
(DeviceError for the wire codecs, FileFormatError for the files), never another exception."""

import copy
import dataclasses
import json
import math
import struct
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hrca.assembly.skill import Skill
from hrca.cell.config import SAFETY_BOUNDS, CellConfig, load_cell_config
from hrca.dmp import PoseDMP
from hrca.dmp.synthetic import synthetic_demonstration
from hrca.errors import DeviceError, FileFormatError
from hrca.geometry import Pose
from hrca.hardware.mxt import (
    PACKET_SIZE,
    Command,
    DataType,
    MxtBlock,
    MxtPacket,
    MxtPose,
    decode,
    encode,
)
from hrca.hardware.netft import RECORD_SIZE, RDTRecord, decode_record, encode_record
from hrca.recording import Demonstration, DemonstrationWriter, read_demonstration
from hrca.vision.labelme import Annotation, read_labelme
from hrca.vision.model import ModelConfig, read_model_sidecar, write_model_sidecar

FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

U16 = st.integers(0, 0xFFFF)
U32 = st.integers(0, 2**32 - 1)
I32 = st.integers(-(2**31), 2**31 - 1)
#: Numbers within float32's range; a packet carries them as float32.
F32_RANGE = st.floats(-3e38, 3e38, allow_nan=False)
#: Any JSON value (what a file may hold where hrca expects one thing).
JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
#: Relative error of a float64 stored as float32 (half its machine epsilon), and the smallest
#: float32 (below it a number becomes a subnormal or 0).
F32_REL, F32_TINY = 2.0**-24, 1.2e-38


def value_or_error(read, documented: type[Exception], names: str):
    """``read()``, or None where it raised `documented` with `names` in its message; any other
    exception propagates (and fails the test)."""
    try:
        return read()
    except documented as error:
        message = str(error)
    if names not in message:
        raise AssertionError(f"the error does not name {names!r}: {message}")
    return None


def _data(kind: DataType):
    if kind is DataType.NULL:
        return st.none()
    if kind in (DataType.POSE, DataType.POSE_FILTERED, DataType.FB_POSE):
        return st.builds(MxtPose, *[F32_RANGE] * 8, U32, U32)
    if kind in (DataType.JOINT, DataType.JOINT_FILTERED, DataType.FB_JOINT):
        return st.tuples(*[F32_RANGE] * 8)
    return st.tuples(*[I32] * 8)


@st.composite
def mxt_packets(draw):
    """(packet, reply): a packet whose every field is in range and whose data match their type."""
    reply = draw(st.booleans())
    command = draw(st.sampled_from(Command))
    send_type, recv_type = draw(st.sampled_from(DataType)), draw(st.sampled_from(DataType))
    kind = recv_type if reply else send_type
    assume(not (command is Command.MOVE and not reply and kind is DataType.NULL))
    blocks = []
    for _ in range(3):
        block_type = draw(st.sampled_from(DataType))
        blocks.append(MxtBlock(block_type, draw(_data(block_type))))
    packet = MxtPacket(
        command,
        send_type,
        recv_type,
        draw(_data(kind)),
        *draw(st.tuples(*[U16] * 6)),
        c_count=draw(U32),
        blocks=tuple(blocks),
    )
    return packet, reply


def _numbers(data) -> tuple:
    if data is None:
        return ()
    return dataclasses.astuple(data) if isinstance(data, MxtPose) else tuple(data)


def _same_through_float32(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(
        x == y
        if isinstance(x, int) and isinstance(y, int) and not isinstance(y, float)
        else math.isclose(x, y, rel_tol=F32_REL, abs_tol=F32_TINY)
        for x, y in zip(a, b, strict=True)
    )


@FAST
@given(mxt_packets())
def test_an_mxt_packet_decodes_to_what_was_encoded(case):
    packet, reply = case
    raw = encode(packet, reply=reply)
    assert len(raw) == PACKET_SIZE
    back = decode(raw, reply=reply)
    assert (back.command, back.send_type, back.recv_type) == (
        packet.command,
        packet.send_type,
        packet.recv_type,
    )
    fields = (
        "send_io_type",
        "recv_io_type",
        "bit_top",
        "bit_mask",
        "io_data",
        "t_count",
        "c_count",
    )
    assert [getattr(back, f) for f in fields] == [getattr(packet, f) for f in fields]
    assert _same_through_float32(_numbers(back.data), _numbers(packet.data))
    for got, sent in zip(back.blocks, packet.blocks, strict=True):
        assert got.recv_type == sent.recv_type
        assert _same_through_float32(_numbers(got.data), _numbers(sent.data))
    assert encode(back, reply=reply) == raw  # float32 values survive exactly the second time


@st.composite
def mxt_datagrams(draw):
    """Datagrams of any length; mostly 196 bytes with known type codes, so the body is parsed."""
    if draw(st.booleans()):
        return draw(st.binary(max_size=2 * PACKET_SIZE))
    head = struct.pack(
        "<4H",
        draw(st.sampled_from(Command) | U16),
        draw(st.sampled_from(DataType)),
        draw(st.sampled_from(DataType)),
        draw(U16),
    )
    body = bytearray(draw(st.binary(min_size=PACKET_SIZE - 8, max_size=PACKET_SIZE - 8)))
    for at in (56, 100, 144):  # the three block types (offsets in the body)
        struct.pack_into("<H", body, at, draw(st.sampled_from(DataType)))
    return head + bytes(body)


@FAST
@given(mxt_datagrams(), st.booleans())
def test_any_datagram_is_an_mxt_packet_or_a_device_error(raw, reply):
    packet = value_or_error(lambda: decode(raw, reply=reply), DeviceError, "Mxt packet")
    if packet is not None:
        assert isinstance(packet, MxtPacket)
        assert len(raw) == PACKET_SIZE


@FAST
@given(U32, U32, U32, st.tuples(*[I32] * 6))
def test_an_rdt_record_decodes_to_what_was_encoded(rdt_sequence, ft_sequence, status, counts):
    record = RDTRecord(rdt_sequence, ft_sequence, status, counts)
    raw = encode_record(record)
    assert len(raw) == RECORD_SIZE
    assert decode_record(raw) == record


@FAST
@given(st.integers(), st.integers(), st.integers(), st.lists(st.integers(), max_size=8))
def test_an_rdt_record_out_of_range_is_a_device_error_or_encodes(a, b, status, counts):
    record = RDTRecord(a, b, status, tuple(counts))
    in_range = (
        all(0 <= v < 2**32 for v in (a, b, status))
        and len(counts) == 6
        and all(-(2**31) <= c < 2**31 for c in counts)
    )
    if in_range:
        assert decode_record(encode_record(record)) == record
    else:
        with pytest.raises(DeviceError, match="RDT record"):
            encode_record(record)


@FAST
@given(st.binary(max_size=80))
def test_any_bytes_are_an_rdt_record_or_a_device_error(raw):
    if len(raw) == RECORD_SIZE:
        assert encode_record(decode_record(raw)) == raw
    else:
        with pytest.raises(DeviceError, match=f"{RECORD_SIZE} bytes expected, got {len(raw)}"):
            decode_record(raw)


# -- files ----------------------------------------------------------------------------------


def _skill(seed: int, n_basis: int) -> Skill:
    rng = np.random.default_rng(seed)
    demo = synthetic_demonstration(rng, 1.0, 60)
    dmp = PoseDMP.fit(demo.times, demo.positions, demo.quaternions, n_basis=n_basis)
    end = Pose(rng.normal(size=3), rng.normal(size=4))
    return Skill(dmp, end, {"robot": "sim", "seed": seed})


@FEW
@given(st.integers(0, 2**32 - 1), st.integers(6, 15))
def test_a_skill_reads_back_as_written(seed, n_basis):
    skill = _skill(seed, n_basis)
    document = json.loads(json.dumps(skill.to_dict()))
    again = Skill.from_dict(document)
    # JSON keeps every float64 exactly; quaternions are renormalised on reading (an ulp).
    _assert_close(again.to_dict(), skill.to_dict(), ())


def _assert_close(read, written, where: tuple) -> None:
    """The same JSON documents, numbers equal to 1e-15 (relative and absolute)."""
    assert type(read) is type(written), where
    if isinstance(written, dict):
        assert read.keys() == written.keys(), where
        for key in written:
            _assert_close(read[key], written[key], (*where, key))
    elif isinstance(written, list):
        assert len(read) == len(written), where
        for k, (a, b) in enumerate(zip(read, written, strict=True)):
            _assert_close(a, b, (*where, k))
    elif isinstance(written, float):
        assert math.isclose(read, written, rel_tol=1e-15, abs_tol=1e-15), (where, read, written)
    else:
        assert read == written, where


def _paths(document, prefix=()):
    """Every key path into a JSON document."""
    yield prefix
    items = (
        document.items()
        if isinstance(document, dict)
        else (enumerate(document) if isinstance(document, list) else ())
    )
    for key, value in items:
        yield from _paths(value, (*prefix, key))


def _replaced(document, path, value):
    if not path:
        return value
    document = copy.deepcopy(document)
    node = document
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return document


SKILL_DOCUMENT = _skill(7, 6).to_dict()
SKILL_PATHS = list(_paths(SKILL_DOCUMENT))


@FAST
@given(st.sampled_from(SKILL_PATHS), JSON | st.just(float("nan")))
def test_a_skill_file_with_any_field_replaced_loads_or_is_a_format_error(path, value):
    document = _replaced(SKILL_DOCUMENT, path, value)
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "skill.json"
        file.write_text(json.dumps(document))
        skill = value_or_error(lambda: Skill.load(file), FileFormatError, "skill.json")
    assert skill is None or isinstance(skill, Skill)


MINIMAL_CELL = """version = 1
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
[safety]
"""


def _cell(text: str) -> CellConfig:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "cell.toml"
        path.write_text(text)
        return load_cell_config(path)


def test_the_minimal_cell_loads():
    assert _cell(MINIMAL_CELL).tool.mass == 0.5


def _beyond(largest: float):
    """Values of a [safety] limit outside (0, largest]."""
    return st.floats(largest * (1 + 1e-9), 1e12) | st.floats(-1e12, 0.0) | st.just(float("inf"))


@FAST
@given(
    st.sampled_from(sorted(SAFETY_BOUNDS)).flatmap(
        lambda n: st.tuples(st.just(n), _beyond(SAFETY_BOUNDS[n][0]))
    )
)
def test_a_safety_limit_out_of_range_is_a_format_error_naming_it(case):
    name, value = case
    text = MINIMAL_CELL.replace("[safety]\n", f"[safety]\n{name} = {_toml_float(value)}\n")
    with pytest.raises(FileFormatError, match=rf"cell\.toml: safety\.{name}: expected"):
        _cell(text)


def _toml_float(value: float) -> str:
    return "inf" if value == math.inf else repr(float(value))


@FAST
@given(
    st.sampled_from(
        [
            ("tool", "mass_kg", st.floats(-1e9, -1e-9)),
            ("ktc", "cutoff_hz", st.floats(-1e9, 0.0)),
            ("ktc", "bias_blend", st.floats(-1e9, 0.0)),  # a time constant [s]
            ("force_torque", "rate_hz", st.floats(-1e9, 0.0)),
            ("force_torque", "counts_per_force", st.floats(-1e9, 0.0)),
        ]
    ).flatmap(lambda c: st.tuples(st.just(c[0]), st.just(c[1]), c[2]))
)
def test_a_field_out_of_range_is_a_format_error_naming_it(case):
    table, name, value = case
    lines = [line for line in MINIMAL_CELL.splitlines() if not line.startswith(f"{name} =")]
    at = lines.index(f"[{table}]") + 1
    lines.insert(at, f"{name} = {_toml_float(value)}")
    with pytest.raises(FileFormatError, match=rf"cell\.toml: {table}\.{name}: expected"):
        _cell("\n".join(lines) + "\n")


@FAST
@given(st.text(max_size=200) | st.sampled_from(MINIMAL_CELL.splitlines()).map(lambda s: s + "\n"))
def test_any_text_is_a_cell_or_a_format_error(text):
    cell = value_or_error(lambda: _cell(text), FileFormatError, "cell.toml")
    assert cell is None or isinstance(cell, CellConfig)


SHAPE = st.fixed_dictionaries(
    {"label": st.sampled_from(["hole", "bar"]) | JSON, "points": JSON},
    optional={
        "shape_type": st.sampled_from(["polygon", "circle", "rectangle"]) | JSON,
        "group_id": JSON,
    },
)


@FAST
@given(
    st.fixed_dictionaries(
        {
            "shapes": st.lists(SHAPE, max_size=3) | JSON,
            "imagePath": JSON,
            "imageHeight": st.integers(-2, 40) | JSON,
            "imageWidth": st.integers(-2, 40) | JSON,
        },
        optional={"imageData": JSON},
    )
)
def test_any_labelme_document_is_an_annotation_or_a_format_error(document):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "frame.json"
        path.write_text(json.dumps(document))
        annotation = value_or_error(lambda: read_labelme(path), FileFormatError, "frame.json")
    if annotation is None:
        return
    assert isinstance(annotation, Annotation)
    assert 0 < annotation.width <= 40
    assert 0 < annotation.height <= 40
    for instance in annotation.instances(("hole", "bar")):
        assert instance.mask.shape == (annotation.height, annotation.width)


SIDECAR_FIELDS = sorted(ModelConfig().to_dict())


@FAST
@given(st.sampled_from(SIDECAR_FIELDS), JSON)
def test_a_sidecar_with_any_config_field_replaced_reads_or_is_a_format_error(name, value):
    with tempfile.TemporaryDirectory() as folder:
        sidecar = write_model_sidecar(Path(folder) / "m.safetensors", ModelConfig())
        document = json.loads(sidecar.read_text())
        document["config"][name] = value
        sidecar.write_text(json.dumps(document))
        read = value_or_error(lambda: read_model_sidecar(sidecar), FileFormatError, "m.json: bad")
    if read is None:
        return
    config, _ = read
    assert config.box_nms > 0
    assert all(s > 0 for level in config.anchor_sizes for s in level)


@pytest.fixture(scope="module")
def demonstration_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("demo") / "demo.h5"
    demo = synthetic_demonstration(np.random.default_rng(3), 0.5, 10)
    with DemonstrationWriter(
        path,
        robot="sim",
        controller="ktc",
        gains={"stiffness": np.full(6, 800.0)},
        T_tool_sensor=Pose(),
        sensor_frame="ft",
        T_base_hole=Pose([0.5, 0.0, 0.1]),
    ) as writer:
        for k in range(10):
            tool = Pose(demo.positions[k], demo.quaternions[k])
            writer.append(demo.times[k], tool, np.zeros(6), np.ones(6), np.ones(6), tool)
    return path


def _nodes(path: Path) -> list[str]:
    names = ["/"]
    with h5py.File(path, "r") as f:
        f.visit(lambda name: names.append("/" + name))
    return names


ATTRIBUTE_VALUES = (
    st.integers(-(2**63), 2**63 - 1)
    | st.floats()
    | st.text(st.characters(blacklist_characters="\0"), max_size=10)
    | st.booleans()
    | st.lists(st.floats(), max_size=5).map(np.array)
)


@FAST
@given(data=st.data())
def test_a_demonstration_with_any_attribute_or_dataset_changed_reads_or_is_a_format_error(
    demonstration_file, data
):
    nodes = _nodes(demonstration_file)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "edited.h5"
        path.write_bytes(demonstration_file.read_bytes())
        with h5py.File(path, "r+") as f:
            name = data.draw(st.sampled_from(nodes))
            node = f[name]
            action = data.draw(
                st.sampled_from(["set attribute", "drop attribute", "replace", "drop"])
            )
            if action == "set attribute" or (action == "drop attribute" and not node.attrs):
                key = data.draw(st.sampled_from([*sorted(node.attrs), "extra"]))
                node.attrs[key] = data.draw(ATTRIBUTE_VALUES)
            elif action == "drop attribute":
                del node.attrs[data.draw(st.sampled_from(sorted(node.attrs)))]
            elif name != "/":
                del f[name]
                if action == "replace":
                    shape = data.draw(st.lists(st.integers(0, 5), max_size=3).map(tuple))
                    f[name] = np.zeros(
                        shape, dtype=data.draw(st.sampled_from(["f8", "i4", "?", "S4"]))
                    )
        demo = value_or_error(lambda: read_demonstration(path), FileFormatError, "edited.h5")
    assert demo is None or isinstance(demo, Demonstration)


@FEW
@given(st.binary(max_size=600))
def test_any_bytes_are_a_demonstration_or_a_format_error(raw):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bytes.h5"
        path.write_bytes(b"\x89HDF\r\n\x1a\n" + raw)
        with pytest.raises(FileFormatError, match=r"bytes\.h5"):
            read_demonstration(path)

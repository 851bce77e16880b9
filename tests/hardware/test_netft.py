"""NetFTSensor against the fake Net F/T: RDT bytes, scaling, staleness, saturation, tare,
the sensor's own bias, and dropped, duplicated, reordered and malformed records."""

import socket
import struct
import time

import numpy as np
import pytest
from hardware_fakes import wait_for

from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.hardware.netft import NetFTSensor, RDTCommand, decode_record, encode_request


def test_request_and_record_bytes():
    assert encode_request(RDTCommand.START_STREAMING) == bytes.fromhex("1234000200000000")
    assert encode_request(RDTCommand.BIAS, 5) == bytes.fromhex("1234004200000005")
    raw = struct.pack(">III6i", 7, 6, 0x80000000, 1, -2, 3, -4, 5, -6)
    record = decode_record(raw)
    assert (record.rdt_sequence, record.ft_sequence, record.status) == (7, 6, 0x80000000)
    assert record.counts == (1, -2, 3, -4, 5, -6)
    with pytest.raises(DeviceError, match="36 bytes expected, got 35"):
        decode_record(raw[:-1])


def test_streams_scaled_readings_and_stops_on_close(fake_netft):
    fake_netft.wrench = np.array([1.5, -2.0, 3.25, 0.1, -0.2, 0.3])
    with fake_netft.sensor() as sensor:
        assert fake_netft.requests[0] == (0x1234, 2, 0)
        assert wait_for(lambda: sensor.read().force[0] == pytest.approx(1.5, abs=1e-6))
        wrench = sensor.read()
        np.testing.assert_allclose(wrench.as_array(), fake_netft.wrench, atol=1e-6)
        assert not wrench.saturated
        assert abs(wrench.time - time.monotonic()) < 1.0
    assert wait_for(lambda: fake_netft.requests[-1] == (0x1234, 0, 0))
    assert wait_for(lambda: not fake_netft.streaming())


def test_staleness_shows_in_the_time(fake_netft):
    with fake_netft.sensor() as sensor:
        fake_netft.paused = True
        time.sleep(0.05)
        first = sensor.read().time
        time.sleep(0.05)
        assert sensor.read().time == first
        assert time.monotonic() - first >= 0.05
        fake_netft.paused = False
        assert wait_for(lambda: sensor.read().time > first)


def test_saturation_from_status_and_range(fake_netft):
    with fake_netft.sensor(force_range=50.0) as sensor:
        fake_netft.status = 0x00010000
        assert wait_for(lambda: sensor.read().saturated)
        assert sensor.statistics().status == 0x00010000
        fake_netft.status = 0
        assert wait_for(lambda: not sensor.read().saturated)
        fake_netft.wrench = np.array([0.0, 60.0, 0.0, 0.0, 0.0, 0.0])
        assert wait_for(lambda: sensor.read().saturated)


def test_tare_is_a_software_bias(fake_netft):
    offset = np.array([2.0, -1.0, 9.5, 0.05, 0.02, -0.01])
    fake_netft.wrench = offset
    with fake_netft.sensor() as sensor:
        bias = sensor.tare(20)
        np.testing.assert_allclose(bias.as_array(), offset, atol=1e-6)
        np.testing.assert_allclose(sensor.read().as_array(), 0.0, atol=1e-6)
        fake_netft.wrench = offset + np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])
        assert wait_for(lambda: sensor.read().force[2] == pytest.approx(-5.0, abs=1e-6))
        with pytest.raises(InvalidInputError, match="tare needs 1 to 4096"):
            sensor.tare(0)


def test_bias_on_the_sensor(fake_netft):
    fake_netft.wrench = np.array([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    with fake_netft.sensor() as sensor:
        sensor.bias_sensor()
        assert wait_for(lambda: (0x1234, 0x42, 0) in fake_netft.requests)
        assert wait_for(lambda: abs(sensor.read().force[0]) < 1e-6)


@pytest.mark.parametrize("kind", ["drop", "duplicate", "reorder", "short"])
def test_faulty_records_are_counted(fake_netft, kind):
    with fake_netft.sensor() as sensor:
        before = sensor.statistics().samples
        fake_netft.inject(kind)
        assert wait_for(lambda: sensor.statistics().samples > before + 10)
        figures = sensor.statistics()
    expected = {"drop": "dropped", "duplicate": "duplicated", "reorder": "reordered"}
    if kind == "short":
        assert figures.malformed == 1
        assert "36 bytes expected, got 20" in sensor.last_error
    else:
        assert getattr(figures, expected[kind]) == 1
        # A record held back and sent late leaves a gap that it fills too late.
        assert figures.dropped == (1 if kind in ("drop", "reorder") else 0)


def test_no_sensor_is_a_clear_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        sensor = NetFTSensor("127.0.0.1", 1e6, 1e6, 500.0, Pose(), 200.0, 4.0, port=port)
        sensor.first_sample_timeout = 0.2
        with pytest.raises(
            DeviceError, match=f"no F/T sample from the Net F/T at 127.0.0.1:{port}"
        ):
            sensor.connect()
    with pytest.raises(DeviceError, match="not connected"):
        sensor.read()

"""The F/T sensor read through the robot controller: P_FsCurD lines over TCP."""

import numpy as np
import pytest
from hardware_fakes import FakeFsPrinter, wait_for

from hrca.errors import DeviceError
from hrca.geometry import Pose
from hrca.hardware.controller_ft import MelfaPrintSource, parse_position_line
from hrca.hardware.wrench_stream import StreamedForceTorqueSensor


@pytest.mark.parametrize(
    "line",
    [
        "(+1.00,-2.00,+3.50,+0.10,-0.20,+0.30,+0.00,+0.00)(0,0)",
        "( 1, -2, 3.5, 0.1, -0.2, 0.3)",
        "P_FsCurD=(+1.00,-2.00,+3.50,+0.10,-0.20,+0.30)(7,0)",
    ],
)
def test_printed_positions_parse(line):
    np.testing.assert_allclose(parse_position_line(line), [1.0, -2.0, 3.5, 0.1, -0.2, 0.3])


@pytest.mark.parametrize("line", ["", "(1,2,3)(0,0)", "(a,b,c,d,e,f)", "1,2,3,4,5,6"])
def test_bad_lines_are_rejected(line):
    with pytest.raises(DeviceError, match="malformed P_FsCurD line"):
        parse_position_line(line)


def sensor_on(fake: FakeFsPrinter, **options) -> StreamedForceTorqueSensor:
    source = MelfaPrintSource("127.0.0.1", fake.port, **options)
    return StreamedForceTorqueSensor(source, fake.rate, Pose(), 200.0, 4.0)


def test_readings_come_through_the_controller():
    with FakeFsPrinter() as fake:
        fake.wrench = np.array([4.0, -3.0, 12.5, 0.25, 0.0, -0.125])
        with sensor_on(fake, force_scale=2.0) as sensor:
            assert wait_for(lambda: sensor.read().force[2] == pytest.approx(25.0))
            np.testing.assert_allclose(sensor.read().torque, [0.25, 0.0, -0.125])
            fake.garbage_next = 1
            assert wait_for(lambda: sensor.statistics().malformed == 1)
            assert "malformed P_FsCurD line" in sensor.last_error
            np.testing.assert_allclose(sensor.tare(5).force, [8.0, -6.0, 25.0])


def test_a_closed_stream_is_reported():
    with FakeFsPrinter() as fake, sensor_on(fake) as sensor:
        fake.stop()

        def failed() -> bool:
            try:
                sensor.read()
            except DeviceError:
                return True
            return False

        assert wait_for(failed)
        with pytest.raises(DeviceError, match="closed the connection"):
            sensor.read()


def test_no_controller_is_a_clear_error():
    with FakeFsPrinter() as fake:
        port = fake.port
    source = MelfaPrintSource("127.0.0.1", port, connect_timeout=0.2)
    with pytest.raises(DeviceError, match="cannot reach the robot controller"):
        StreamedForceTorqueSensor(source, 100.0, Pose(), 200.0, 4.0).connect()

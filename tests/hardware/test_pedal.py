"""EvdevPedal on injected evdev events: bouncing presses become single presses."""

import sys

import pytest

from hrca.errors import DeviceError, InvalidInputError
from hrca.hardware.pedal import EvdevPedal, key_code

evdev = pytest.importorskip("evdev")
KEY_B = evdev.ecodes.KEY_B
EV_KEY, EV_SYN = evdev.ecodes.EV_KEY, evdev.ecodes.EV_SYN


def key(t: float, value: int, code: int = KEY_B):
    seconds = int(t)
    return evdev.InputEvent(seconds, round((t - seconds) * 1e6), EV_KEY, code, value)


def bouncing_press(t: float):
    """A press that bounces twice, with SYN reports, then a bouncy release."""
    events = []
    for dt, value in ((0.0, 1), (0.002, 0), (0.004, 1), (0.007, 0), (0.009, 1), (0.2, 0)):
        events.append(key(t + dt, value))
        events.append(evdev.InputEvent(int(t + dt), 0, EV_SYN, 0, 0))
    events.append(key(t + 0.203, 1))  # a bounce on release
    events.append(key(t + 0.204, 0))
    return events


def test_bouncing_presses_are_single_presses():
    events = bouncing_press(10.0) + bouncing_press(11.0) + bouncing_press(12.5)
    with EvdevPedal(events, "KEY_B", debounce=0.05) as pedal:
        presses = [pedal.wait(1.0) for _ in range(3)]
        assert all(p is not None for p in presses)
        assert presses[0].time <= presses[1].time <= presses[2].time
        assert pedal.wait(0.05) is None
        assert pedal.bounces == 9


def test_other_keys_and_repeats_are_ignored():
    events = [key(1.0, 1, evdev.ecodes.KEY_A), key(2.0, 1), key(2.5, 2), key(2.6, 2), key(3.0, 0)]
    with EvdevPedal(events, "KEY_B") as pedal:
        assert pedal.wait(1.0) is not None
        assert pedal.wait(0.05) is None
        assert pedal.poll() is None


def test_a_failing_device_is_reported():
    def unplugged():
        yield key(1.0, 1)
        raise OSError(19, "No such device")

    with EvdevPedal(unplugged(), "KEY_B") as pedal:
        assert pedal.wait(1.0) is not None  # the press before the failure is kept
        with pytest.raises(DeviceError, match="No such device"):
            pedal.wait(1.0)


def test_configuration_errors():
    assert key_code("KEY_B") == KEY_B
    with pytest.raises(InvalidInputError, match="evdev key name"):
        EvdevPedal([], "B")
    with pytest.raises(InvalidInputError, match="debounce"):
        EvdevPedal([], "KEY_B", debounce=0.0)
    with pytest.raises(DeviceError, match="cannot open the pedal /dev/input/nonexistent"):
        EvdevPedal.open("/dev/input/nonexistent")


def test_without_evdev_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "evdev", None)
    with pytest.raises(DeviceError, match=r"install hrca\[pedal\]"):
        EvdevPedal([], "KEY_B")

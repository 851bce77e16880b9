"""The fault experiment: whole sessions with one fault each end with the robot holding and a
clear message (or the documented recovery), no unsafe command and no recorded sample lost;
and what each injected fault does to a device."""

import json
from pathlib import Path

import numpy as np
import pytest

from hrca.devices import StepEvent, Wrench
from hrca.errors import DeviceError, InvalidInputError
from hrca.experiments.fault_injection import (
    FAULTS,
    SPIKE,
    Arming,
    FaultyForceTorque,
    FaultyPedal,
)
from hrca.experiments.faults import cases, faults_experiment

TWIN_CELL = Path(__file__).resolve().parents[2] / "configs" / "twin-cell.toml"


class Readings:
    """A sensor whose reading i has time i ms and force (0, 0, i) N."""

    rate, T_tool_sensor = 1000.0, None

    def __init__(self):
        self.i = 0

    def read(self):
        self.i += 1
        return Wrench(1e-3 * self.i, np.array([0.0, 0.0, self.i]), np.zeros(3))


@pytest.mark.parametrize("fault", [f for f in FAULTS if f.startswith("ft_")])
def test_an_ft_fault_acts_from_its_arming_on(fault):
    sensor = FaultyForceTorque(Readings(), fault, Arming(0.0025))
    first = sensor.read()
    assert first.force[2] == 1.0  # not armed yet: as read
    sensor.read()
    if fault == "ft_gone":
        with pytest.raises(DeviceError, match="stopped"):
            sensor.read()
        return
    third, fourth = sensor.read(), sensor.read()
    if fault == "ft_stale":
        assert third == fourth  # the same sample, its old time
    elif fault == "ft_nan":
        assert third.broken
    elif fault == "ft_saturated":
        assert third.saturated
    elif fault == "ft_spike":
        assert third.force[2] == pytest.approx(3.0 + SPIKE)
        assert fourth.force[2] == pytest.approx(4.0)  # one reading only
    elif fault == "ft_bias_jump":
        assert fourth.force[2] - 4.0 == pytest.approx(15.0)


class Presses:
    def __init__(self, times):
        self.times = list(times)

    def poll(self):
        return StepEvent(self.times.pop(0)) if self.times else None


class Clock:
    t = 0.0

    def now(self):
        return self.t


@pytest.mark.parametrize(("fault", "echoes"), [("pedal_bounce", 2), ("pedal_twice", 1)])
def test_a_pedal_fault_echoes_every_press(fault, echoes):
    clock = Clock()
    pedal = FaultyPedal(Presses([1.0]), fault, Arming(0.0), clock)
    assert pedal.poll() == StepEvent(1.0)
    clock.t = 2.0
    assert [pedal.poll() for _ in range(echoes + 1)][-1] is None
    with pytest.raises(InvalidInputError):
        FaultyPedal(Presses([]), "ft_nan", Arming(0.0), clock)


def test_every_case_is_listed_once():
    listed = cases()
    assert len(listed) == len(set(listed))
    assert ("mxt_lost_20", "assembly (protocol twin)") in listed
    assert not any("protocol" in session for _, session in cases(protocol=False))
    assert ("camera_no_frame", "teaching") not in listed  # the twin teaches with no camera
    assert {"recording_killed", "recording_disk_full"} <= {f for f, _ in listed}


def test_sessions_under_faults_hold_and_lose_nothing(tmp_path, skill):
    chosen = [
        ("ft_stale", "assembly"),
        ("pedal_twice", "assembly"),
        ("ft_gone", "teaching"),
        ("recording_killed", "teaching"),
        ("rdt_gone_1s", "assembly (protocol twin)"),
    ]
    rows = faults_experiment(skill, "classical", tmp_path, chosen, twin_config=TWIN_CELL)
    document = json.loads((tmp_path / "results.json").read_text())
    assert document["format"] == "hrca.experiment.faults"
    assert [(c["fault"], c["session"]) for c in document["cases"]] == chosen
    by = {(r["fault"], r["session"]): r for r in rows}
    for row in rows:
        assert row["unsafe_commands"] == 0, row
        assert row["samples_lost"] == 0, row
        assert row["held"] in (True, None), row
    # A stale F/T stream stops the insertion (no force limit could act on it) ...
    stale = by["ft_stale", "assembly"]
    assert stale["outcome"] == "failed"
    assert "stale" in stale["message"]
    # ... a second press 0.3 s after the first does not end the hold before the parts are on
    twice = by["pedal_twice", "assembly"]
    assert twice["outcome"] == "success", twice
    assert twice["hold_s"] > 2.0
    # ... a stream gone mid-demonstration holds the robot, the samples so far kept.
    assert "F/T stream stopped" in by["ft_gone", "teaching"]["message"]
    # ... the F/T stream gone under the real driver is a stale reading: the robot holds.
    gone = by["rdt_gone_1s", "assembly (protocol twin)"]
    assert gone["outcome"] == "failed"
    assert "stale" in gone["message"]
    killed = by["recording_killed", "teaching"]
    assert killed["held"] is None
    assert "killed" in killed["message"]
    assert "| ft_stale | assembly | failed | yes |" in (tmp_path / "report.md").read_text()

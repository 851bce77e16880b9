"""SinglePresses: a bounce or a second press meant as the same one is not the next step."""

from hrca.devices import SinglePresses, StepEvent


class Pedal:
    def __init__(self, times, clock):
        self.times, self.clock = list(times), clock

    def poll(self):
        if self.times and self.times[0] <= self.clock.t:
            return StepEvent(self.times.pop(0))
        return None

    def wait(self, timeout):
        end = self.clock.t + timeout
        while self.clock.t < end:
            if (event := self.poll()) is not None:
                return event
            self.clock.t = min(end, self.clock.t + 0.005)
        return None


class Clock:
    t = 0.0

    def now(self):
        return self.t

    def sleep(self, duration):
        self.t += duration


def test_presses_closer_than_the_interval_are_one():
    clock = Clock()
    pedal = SinglePresses(Pedal([1.0, 1.008, 1.017, 1.3, 2.0, 2.2], clock), clock)
    assert pedal.wait(5.0) == StepEvent(1.0)  # its bounces and the press 0.3 s later dropped
    assert pedal.wait(5.0) == StepEvent(2.0)
    assert pedal.wait(1.0) is None  # 2.2 s was a repeat of 2.0 s
    assert clock.t >= 3.0 - 1e-9  # and the wait went on to its end, not back at the repeat


def test_poll_skips_repeats():
    clock = Clock()
    clock.t = 10.0
    pedal = SinglePresses(Pedal([1.0, 1.2, 3.0], clock), clock, interval=0.5)
    assert pedal.poll() == StepEvent(1.0)
    assert pedal.poll() == StepEvent(3.0)
    assert pedal.poll() is None

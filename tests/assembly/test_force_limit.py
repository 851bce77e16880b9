"""The insertion's force limits: a squeeze over the quasi-static limit, averaged over the
window, aborts; the spike of an impact does not, unless it passes the impact limit."""

from hrca.assembly.task import TaskSettings, force_over_limit

SETTINGS = TaskSettings()  # 40 N over 20 ms, 80 N for any reading
QUIET = [0.5] * 6  # a 20 ms window at the 3.5 ms cycle


def test_the_spike_of_an_impact_passes():
    # As in the twin when a bolt's collar meets the bar at 57 mm/s: 60 N, then 18, 4, ...
    spike = [0.5, 0.5, 0.5, 60.3, 17.7, 4.1, 1.1, 1.0, 1.5]
    for k in range(1, len(spike) + 1):
        assert force_over_limit(spike[max(0, k - 6) : k], SETTINGS) is None


def test_a_squeeze_over_the_limit_aborts_within_the_window():
    forces, k = list(QUIET), 0
    while force_over_limit(forces[-6:], SETTINGS) is None:
        forces.append(50.0)
        k += 1
    assert k == 5  # 5 readings of 50 N and one of 0.5: a mean of 41.8 N
    assert force_over_limit(forces[-6:], SETTINGS) == (
        "contact force 41.8 N (mean over 20 ms) above the 40 N limit"
    )


def test_one_reading_over_the_impact_limit_aborts():
    assert force_over_limit([*QUIET[:5], 85.0], SETTINGS) == (
        "contact force 85.0 N above the 80 N impact limit"
    )

"""The DMP demo job reaches and holds every goal it picks."""

from hrca.experiments.dmp_demo import run_dmp_demo


def test_demo_reaches_all_goals(tmp_path):
    report = run_dmp_demo(11, tmp_path, n_goals=4)
    assert report.reproduction_mm <= 0.01
    assert report.reproduction_deg <= 0.005
    assert len(report.goals) == 4
    for goal in report.goals:
        assert 20.0 <= goal.offset_mm <= 80.0
        assert goal.error_held_mm <= 0.1
        assert goal.error_held_deg <= 0.01
    assert report.plot_path.exists()
    assert report.skill_path.exists()

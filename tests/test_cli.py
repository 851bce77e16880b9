"""The command line."""

import json

from typer.testing import CliRunner

from hrca import __version__
from hrca.cli import app

runner = CliRunner()


def test_help_lists_the_commands():
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for command in ("demo", "lasa"):
        assert command in result.output


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert __version__ in result.output


def test_dmp_demo_writes_a_skill_and_a_plot(tmp_path):
    result = runner.invoke(app, ["dmp-demo", "--out", str(tmp_path), "--goals", "2", "--seed", "3"])
    assert result.exit_code == 0, result.output
    assert "Reproduction of the demonstration" in result.output
    skill = json.loads((tmp_path / "dmp_demo_skill.json").read_text())
    assert skill["format"] == "hrca.dmp.pose"
    assert (tmp_path / "dmp_demo.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_lasa_command_reports_the_mean(tmp_path):
    result = runner.invoke(app, ["lasa", "--shape", "Angle", "--shape", "Line"])
    assert result.exit_code == 0, result.output
    assert "Mean RMSE over 2 shapes" in result.output


def test_lasa_unknown_shape_fails_cleanly():
    result = runner.invoke(app, ["lasa", "--shape", "Circle"])
    assert result.exit_code == 1
    assert "no shape 'Circle'" in result.output


def test_demo_into_a_file_instead_of_a_folder_fails_cleanly(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = runner.invoke(app, ["demo", "--out", str(blocker)])
    assert result.exit_code == 1
    assert "error:" in result.output


def test_learn_then_assemble_in_the_twin(tmp_path):
    from hrca.experiments.ktc import teach

    teach("ktc", scene_seed=0, person_seed=100, out=tmp_path / "demo.h5")
    learned = runner.invoke(
        app, ["learn", str(tmp_path / "demo.h5"), "--out", str(tmp_path / "s.json")]
    )
    assert learned.exit_code == 0, learned.output
    result = runner.invoke(
        app,
        [
            "assemble",
            "--skill",
            str(tmp_path / "s.json"),
            "--hole",
            "1",
            "--seed",
            "31",
            "--detector",
            "classical",
            "--out",
            str(tmp_path / "run"),
        ],
    )
    assert result.exit_code == 0, result.output
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["success"]
    assert run["hole"] == 1
    assert [s["step"] for s in run["steps"]] == [
        "wait_for_bar",
        "localize",
        "insert",
        "hold",
        "release",
    ]
    assert (tmp_path / "run" / "insertion.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_hole_and_missing_skill_fail_cleanly(tmp_path):
    result = runner.invoke(app, ["assemble", "--skill", str(tmp_path / "none.json"), "--hole", "7"])
    assert result.exit_code == 1
    assert "hole must be 0, 1, 2 or random" in result.output
    result = runner.invoke(app, ["assemble", "--skill", str(tmp_path / "none.json")])
    assert result.exit_code == 1
    assert "error:" in result.output
    result = runner.invoke(app, ["learn", str(tmp_path / "none.h5")])
    assert result.exit_code == 1


def test_detect_writes_an_overlay(tmp_path):
    result = runner.invoke(
        app, ["detect", "--seed", "4", "--detector", "classical", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    assert "Holes found" in result.output
    assert (tmp_path / "overlay.png").read_bytes()[:4] == b"\x89PNG"


def test_vision_synth_writes_labelled_frames_and_eval_refuses_an_empty_folder(tmp_path):
    result = runner.invoke(app, ["vision", "synth", "--n", "2", "--out", str(tmp_path / "d")])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "d").glob("*.json"))[:2] == [
        "00000.json",
        "00000_camera.json",
    ]
    (tmp_path / "empty").mkdir()
    result = runner.invoke(app, ["vision", "eval", "--data", str(tmp_path / "empty")])
    assert result.exit_code == 1
    assert "error:" in result.output

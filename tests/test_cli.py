"""The command line."""

import json
import logging
import os
from pathlib import Path

import h5py
import pytest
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


def test_an_unknown_step_signal_fails_cleanly(tmp_path):
    result = runner.invoke(app, ["demo", "--out", str(tmp_path), "--steps", "voice"])
    assert result.exit_code == 1
    assert "--steps must be pedal or scene, got 'voice'" in result.output


def test_demo_into_a_file_instead_of_a_folder_fails_cleanly(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = runner.invoke(app, ["demo", "--out", str(blocker)])
    assert result.exit_code == 1
    assert "error:" in result.output


def test_learn_then_assemble_in_the_twin(tmp_path):
    from hrca.experiments.ktc import demonstrate

    demonstrate("ktc", scene_seed=0, person_seed=100, out=tmp_path / "demo.h5")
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
            "--correction",
            str(tmp_path / "correction.json"),
        ],
    )
    assert result.exit_code == 0, result.output
    # The camera is right: no search, so the correction file says there is none yet.
    assert "Camera correction: none" in result.output
    assert json.loads((tmp_path / "correction.json").read_text())["observations"] == []
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["success"]
    assert run["search"] is None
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


@pytest.mark.parametrize(
    "arguments",
    [
        ["teach", "--out", "demo.h5", "--person", "-3"],
        ["teach", "--out", "demo.h5", "--seed", "-1"],
        ["demo", "--seed", "-1"],
        ["dmp-demo", "--seed", "-1"],
        ["assemble", "--skill", "skill.json", "--seed", "-1"],
        ["detect", "--seed", "-1"],
        ["experiment", "ktc", "--seed", "-1"],
        ["vision", "train", "--data", "data", "--seed", "-1"],
        ["vision", "synth", "--seed", "-1"],
        ["sim", "view", "--seed", "-1"],
    ],
)
def test_negative_seeds_are_usage_errors(tmp_path, monkeypatch, arguments):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, arguments)
    assert result.exit_code == 2, result.output
    option = arguments[-2]
    assert f"Invalid value for '{option}'" in result.output
    assert "greater than or equal to 0" in result.output
    assert "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["detect", "--live", "--duration", value], f"in (0, 600], got {shown}")
        for value, shown in [("0", "0.0"), ("-1", "-1.0"), ("nan", "nan"), ("inf", "inf")]
    ]
    + [
        (["vision", "eval", "--data", "data", "--score", value], f"in [0, 1], got {shown}")
        for value, shown in [("-1", "-1.0"), ("nan", "nan"), ("5", "5.0")]
    ],
)
def test_durations_and_scores_out_of_range_are_usage_errors(
    tmp_path, monkeypatch, arguments, message
):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, arguments, env={"COLUMNS": "200"})
    assert result.exit_code == 2, result.output
    assert f"Invalid value for '{arguments[-2]}'" in result.output
    assert message in result.output
    assert list(tmp_path.iterdir()) == []


def test_learn_never_writes_over_its_demonstration(tmp_path, write_demonstration):
    path = write_demonstration(tmp_path / "same.h5")
    before = path.read_bytes()
    result = runner.invoke(app, ["learn", str(path), "--out", str(path)])
    assert result.exit_code == 1
    assert result.output == (
        f"error: {path} is the demonstration {path} itself: writing it would destroy it; "
        "choose another file\n"
    )
    assert path.read_bytes() == before


@pytest.mark.parametrize(
    ("target", "kind"),
    [
        ("outdir", "a directory"),
        ("fifo", "a FIFO (named pipe)"),
        (os.devnull, "a character device"),
    ],
)
def test_learn_refuses_an_output_that_is_not_a_regular_file(
    tmp_path, write_demonstration, target, kind
):
    path = write_demonstration(tmp_path / "demo.h5")
    out = tmp_path / target
    if target == "outdir":
        out.mkdir()
    elif target == "fifo":
        os.mkfifo(out)
    result = runner.invoke(app, ["learn", str(path), "--out", str(out)])
    assert result.exit_code == 1
    assert result.output == (
        f"error: {out} is {kind}, not a file: give the path of a file to write\n"
    )
    assert ".tmp" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        {"demo.h5", *([target] if target != os.devnull else [])}
    )


def test_learn_refuses_an_incomplete_demonstration_unless_allowed(tmp_path, write_demonstration):
    partial = write_demonstration(tmp_path / "demo.h5", complete=False)
    out = tmp_path / "skill.json"
    refused = runner.invoke(app, ["learn", str(partial), "--out", str(out)])
    assert refused.exit_code == 1
    assert refused.output.startswith(f"error: the demonstration {partial} is incomplete")
    assert "it holds 858 samples, 3.0 s" in refused.output
    assert "--allow-incomplete" in refused.output
    assert len(refused.output.splitlines()) == 1
    assert not out.exists()
    allowed = runner.invoke(app, ["learn", str(partial), "--out", str(out), "--allow-incomplete"])
    assert allowed.exit_code == 0, allowed.output
    assert out.exists()


def test_learn_reports_the_samples_in_the_file_and_those_kept(tmp_path, write_demonstration):
    path = write_demonstration(tmp_path / "demo.h5")
    out = tmp_path / "skill.json"
    result = runner.invoke(app, ["learn", str(path), "--out", str(out)], env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    kept = json.loads(out.read_text())["source"]["samples"]
    assert 572 <= kept < 858
    assert result.output == (
        f"Learned from {path}: 858 samples (3.0 s) in the file, {kept} kept after trimming the "
        f"rests at both ends ({json.loads(out.read_text())['source']['duration_s']:.1f} s of "
        f"motion). Skill: {out}\n"
    )


def test_messages_with_brackets_are_printed_as_they_are(tmp_path):
    missing = tmp_path / "run[abc]" / "demo.h5"
    result = runner.invoke(app, ["learn", str(missing)])
    assert result.exit_code == 1
    assert result.output == f"error: no demonstration file at {missing}\n"
    cell = tmp_path / "cell[1].toml"
    example = Path(__file__).parents[1] / "configs" / "cell.example.toml"
    text = example.read_text()
    cell.write_text(text[: text.index("[pedal]")] + text[text.index("[gripper]") :])
    result = runner.invoke(
        app, ["teach", "--backend", "melfa", "--config", str(cell), "--out", "demo.h5"]
    )
    assert result.exit_code == 1
    assert result.output == f"error: {cell}: teaching on the cell needs a [pedal]\n"


def test_a_missing_checkpoint_names_the_weights_file(tmp_path):
    (tmp_path / "data").mkdir()
    result = runner.invoke(
        app,
        [
            "vision",
            "eval",
            "--data",
            str(tmp_path / "data"),
            "--model",
            str(tmp_path / "nope.safetensors"),
        ],
    )
    assert result.exit_code == 1
    assert result.output == f"error: no model weights file {tmp_path / 'nope.safetensors'}\n"


def test_warnings_are_console_lines_while_the_command_runs(tmp_path, write_demonstration):
    path = write_demonstration(tmp_path / "demo.h5")
    with h5py.File(path, "r+") as f:
        f["samples/T_base_tool_quaternion"][5] = [1.0 + 2e-4, 0.0, 0.0, 0.0]
    handlers = list(logging.getLogger().handlers)
    result = runner.invoke(
        app, ["learn", str(path), "--out", str(tmp_path / "s.json")], env={"COLUMNS": "300"}
    )
    assert result.exit_code == 0, result.output
    first, second = result.output.splitlines()
    assert first == (
        f"warning: {path}: /samples/T_base_tool_quaternion: normalised 1 quaternion(s) whose "
        "norm was off 1 by up to 0.0002"
    )
    assert second.startswith("Learned from")
    assert logging.getLogger().handlers == handlers  # removed when the command ended


def test_the_camera_correction_is_shown_and_reset(tmp_path):
    from hrca.assembly.correction import CalibrationLearner
    from hrca.geometry import Pose

    path = tmp_path / "correction.json"
    learner = CalibrationLearner()
    learner.observe(Pose([0.5, 0.0, 0.1]), Pose([0.5015, 0.0, 0.1]))  # found 1.5 mm along x
    learner.save(path)
    shown = runner.invoke(app, ["correction", str(path)])
    assert shown.exit_code == 0, shown.output
    assert "1.50 mm, 0.00° from 1 holes found by search" in shown.output
    reset = runner.invoke(app, ["correction", str(path), "--reset"])
    assert reset.exit_code == 0, reset.output
    assert "none (the camera is taken as it is)" in reset.output
    assert CalibrationLearner.load(path).correction().observations == 0
    path.write_text('{"format": "hrca.camera_correction", "version": 1}')
    broken = runner.invoke(app, ["correction", str(path)])
    assert broken.exit_code == 1
    assert "missing field 'max_shift_m'" in broken.output

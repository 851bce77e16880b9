"""The run folder: run.json written atomically, where it can be, with errors naming it."""

import json

import pytest

from hrca.assembly.run_folder import write_run
from hrca.assembly.task import TaskOutcome
from hrca.errors import FileWriteError, InvalidInputError


def test_a_run_folder_is_written_and_bad_places_are_named(tmp_path):
    write_run(tmp_path / "a" / "run", TaskOutcome(message="never started"), {"scene_seed": 3})
    document = json.loads((tmp_path / "a" / "run" / "run.json").read_text())
    assert (document["format"], document["message"]) == ("hrca.assembly.run", "never started")
    assert document["scene_seed"] == 3
    assert (document["search"], document["T_base_hole_seen"], document["verified"]) == (
        None,
        None,
        None,
    )
    (tmp_path / "file").write_text("keep")
    with pytest.raises(FileWriteError) as error:
        write_run(tmp_path / "file" / "run", TaskOutcome())
    assert str(error.value) == (
        f"cannot write {tmp_path / 'file' / 'run' / 'run.json'}: {tmp_path / 'file'} is a file, "
        "not a directory"
    )
    (tmp_path / "b" / "run.json").mkdir(parents=True)
    with pytest.raises(InvalidInputError, match=r"b/run\.json is a directory, not a file"):
        write_run(tmp_path / "b", TaskOutcome())
    assert (tmp_path / "file").read_text() == "keep"
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["run.json"]


def test_run_json_has_the_joint_fit_of_the_bar_with_its_outliers(tmp_path):
    from hrca.geometry import Pose
    from hrca.vision.bar_fit import predict_holes
    from hrca.vision.detections import HoleEstimate
    from hrca.vision.localize import number_holes
    from hrca.vision.pipeline import CELL_BAR

    truth = predict_holes(Pose([0.5, 0.0, 0.12]), CELL_BAR)
    radii = (0.00425, 0.0054, 0.00425)  # hole 1's mask too large
    holes = [
        HoleEstimate(T, T, r, 0.0, 100, 0.0, 100, 0.9, 200, mask_index=i)
        for i, (T, r) in enumerate(zip(truth, radii, strict=True))
    ]
    write_run(tmp_path, TaskOutcome(detections=number_holes(holes, prior=CELL_BAR)))
    document = json.loads((tmp_path / "run.json").read_text())
    assert document["version"] == 3
    bar = document["detections"]["bar"]
    assert bar["consistent"] is True
    assert [h["outlier"] for h in bar["holes"]] == [False, True, False]
    assert bar["holes"][1]["reason"].startswith("radius 5.40 mm is +1.15 mm off")
    assert bar["holes"][1]["radius_residual_m"] == pytest.approx(0.00115, abs=1e-12)
    assert bar["T_base_bar"]["position"] == pytest.approx([0.5, 0.0, 0.12], abs=1e-12)
    write_run(tmp_path / "none", TaskOutcome())
    assert json.loads((tmp_path / "none" / "run.json").read_text())["detections"]["bar"] is None

"""`hrca view`: which records a path names, and the viewer's command line (no viewer is
started here)."""

import subprocess
import sys

import pytest
from typer.testing import CliRunner

from hrca.cli import app
from hrca.cli.view import rrd_files, viewer_command, web_address
from hrca.errors import FileFormatError, HrcaError

runner = CliRunner()


def fake_record(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"RRF2" + bytes(16))
    return path


def test_a_file_is_itself_and_a_folder_its_records_one_level_down(tmp_path):
    teaching = fake_record(tmp_path / "teaching.rrd")
    runs = [fake_record(tmp_path / f"run_{i}" / "run.rrd") for i in (0, 2, 10)]
    fake_record(tmp_path / "run_0" / "deeper" / "old.rrd")  # two levels down: not opened
    (tmp_path / "run_0" / "run.json").write_text("{}")
    assert rrd_files(teaching) == [teaching]
    assert rrd_files(tmp_path) == [teaching, *runs]
    assert rrd_files(tmp_path / "run_2") == [runs[1]]


def test_missing_empty_and_foreign_paths_are_refused(tmp_path):
    with pytest.raises(HrcaError, match="does not exist"):
        rrd_files(tmp_path / "none.rrd")
    with pytest.raises(HrcaError, match=r"holds no \.rrd file"):
        rrd_files(tmp_path)
    (tmp_path / "run.rrd").write_text('{"not": "rerun"}')
    with pytest.raises(FileFormatError, match="is not a rerun record"):
        rrd_files(tmp_path)


def test_the_viewer_is_native_with_a_display_and_served_on_localhost_without(tmp_path):
    files = [tmp_path / "a.rrd", tmp_path / "b.rrd"]
    prefix = [sys.executable, "-m", "rerun", "--bind", "127.0.0.1", "--port", "9876"]
    assert viewer_command(files, display=True) == [*prefix, str(files[0]), str(files[1])]
    served = viewer_command(files, display=False, web_port=9100)
    assert served == [*prefix, "--serve-web", "--web-viewer-port", "9100", *map(str, files)]
    in_browser = viewer_command(files, display=True, web=True)
    assert in_browser[len(prefix)] == "--web-viewer"
    assert web_address(9100, 9876) == (
        "http://127.0.0.1:9100/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
    )


def test_hrca_view_prints_the_address_headless(tmp_path, monkeypatch):
    record = fake_record(tmp_path / "run" / "run.rrd")
    started = []

    def run(command, check):
        started.append(command)
        return subprocess.CompletedProcess(command, 0)

    monkeypatch.setattr(subprocess, "run", run)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = runner.invoke(app, ["view", str(tmp_path / "run")], env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    assert "open http://127.0.0.1:9090/?url=" in result.output
    assert started == [viewer_command([record], display=False)]


def test_hrca_view_of_nothing_fails_cleanly(tmp_path):
    result = runner.invoke(app, ["view", str(tmp_path / "none.rrd")])
    assert result.exit_code == 1
    assert "error:" in result.output
    assert "does not exist" in result.output

"""The soak's loop for a few seconds against the wire-protocol fakes: every cycle's sample
on disk, the link's and the stream's figures and the memory reported."""

import json

from hardware_fakes import arm_cell_file

from hrca.cell.config import load_cell_config
from hrca.experiments.soak import FORMAT, soak


def test_a_short_soak_records_every_cycle(tmp_path, fake_melfa, fake_netft):
    path = arm_cell_file(tmp_path / "cell.toml", fake_melfa.port, fake_netft.port)
    report = soak(load_cell_config(path), 2.0, tmp_path / "soak")
    document = json.loads((tmp_path / "soak" / "results.json").read_text())
    assert document["format"] == FORMAT
    assert report["error"] is None
    assert report["cycles"] > 200  # 2 s at 3.5 ms, on a loaded machine
    assert report["file"]["whole"], report["file"]
    assert report["file"]["times_increasing"]
    assert report["file"]["samples"] == report["recorded"]
    assert report["link"]["cycles"] >= report["cycles"]
    assert report["link"]["cycle_p50"] > 0.0
    assert report["ft_stream"]["samples"] > 100
    assert len(report["memory_bytes"]) >= 2
    # The tool went round its circle: the fake was sent poses 0–4 mm from the start.
    moves = [r["pose"][:3] for r in fake_melfa.received if r["command"] == 1]
    xs = [m[0] for m in moves]
    assert max(xs) - min(xs) > 1.0  # [mm]

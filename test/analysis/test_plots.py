"""PNG figures from analysed bags (tvsmc_ros.analysis.plots)."""

from __future__ import annotations

import struct

import numpy as np
from bag_factory import experiment_messages, make_experiment, write_rosbags_bag

from tvsmc_ros.analysis.plots import _envelope, write_plots
from tvsmc_ros.analysis.report import analyze_bag


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_per_bag_and_overlay_figures(tmp_path) -> None:
    exp = make_experiment(steps=200)
    bag = write_rosbags_bag(tmp_path / "b", experiment_messages(exp))
    reports = [analyze_bag(bag, label="A"), analyze_bag(bag, label="B/2")]
    out = tmp_path / "plots"
    written = write_plots(reports, out)
    names = sorted(p.name for p in written)
    assert "A_positions.png" in names and "B_2_torques.png" in names
    assert {"overlay_positions.png", "overlay_surface.png", "overlay_torques.png"} <= set(names)
    assert len(names) == 13
    for p in written:
        w, h = _png_size(p)
        assert 600 <= w <= 1400 and 300 <= h <= 1400  # legible at 100 dpi
    assert sorted(f.name for f in out.iterdir()) == names  # no temporary files left


def test_joint_states_only_bag_has_no_surface_or_estimates(tmp_path) -> None:
    exp = make_experiment(steps=50)
    msgs = experiment_messages(exp, diagnostics=False)
    written = write_plots([analyze_bag(write_rosbags_bag(tmp_path / "j", msgs))], tmp_path / "p")
    assert sorted(p.stem.split("_", 1)[1] for p in written) == ["errors", "positions", "torques"]


def test_envelope_keeps_extremes_of_long_records() -> None:
    t = np.arange(1_000_000) * 1e-3
    y = np.sin(t)
    y[123_457] = 5.0
    tt, yy = _envelope(t, y, 4000)
    assert tt.size <= 4000 and yy.max() == 5.0 and yy.min() == y.min()

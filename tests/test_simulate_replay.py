"""The synthetic source saves to the recording format; replay gives the same samples back."""

from __future__ import annotations

import numpy as np

from fusionlab.cli.main import main
from fusionlab.runner import repetition_seed
from fusionlab.sources.replay import ReplaySource
from fusionlab.sources.synthetic.source import SyntheticArmSource


def test_simulate_then_replay_is_bit_identical(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        """
[scenario]
repetitions = 2
seed = 5
[[sources]]
label = "flex"
name = "synthetic-arm"
params = { motion = "flexion_extension", duration = 4.0, rate = 50.0 }
[[estimators]]
name = "strapdown"
"""
    )
    out = tmp_path / "rec"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 0
    files = sorted(out.glob("*.npz"))
    assert len(files) == 2
    replayed = list(ReplaySource(path=str(out)).recordings([]))
    direct = list(SyntheticArmSource(motion="flexion_extension", duration=4.0, rate=50.0)
                  .recordings([repetition_seed(5, i) for i in range(2)]))
    for a, b in zip(direct, replayed, strict=True):
        assert a.name == b.name and a.rate == b.rate and a.static_samples == b.static_samples
        for s in a.sensors:
            for field in ("time", "gyr", "acc", "mag"):
                assert np.array_equal(getattr(a.sensors[s], field), getattr(b.sensors[s], field))
            assert a.sensors[s].placement == b.sensors[s].placement
        for j in a.truth.joint_positions:
            assert np.array_equal(a.truth.joint_positions[j], b.truth.joint_positions[j])

"""A reference that is invalid for a whole trial: warned about, and the means say how
many trials they are over."""

from __future__ import annotations

import numpy as np
import pytest

from fusionlab.analysis.results import ScenarioResult
from fusionlab.runner import ReferenceWarning, plan_scenario, run_scenario
from fusionlab.scenario import load_scenario

SCENARIO = """
[scenario]
name = "t"
initial_orientation = "accelerometer"
[[sources]]
name = "replay"
params = {{ path = "{path}", time_column = "t", static_samples = 20 }}
[[estimators]]
name = "strapdown"
[[estimators]]
name = "zhou-hu-kf"
"""


@pytest.fixture()
def trials(tmp_path):
    """Three still trials, identity reference; the second one's reference all zeros (invalid)."""
    header = "t,imu_gyr_x,imu_gyr_y,imu_gyr_z,imu_acc_x,imu_acc_y,imu_acc_z,imu_quat_w,imu_quat_x,imu_quat_y,imu_quat_z"
    for k in range(3):
        rng = np.random.default_rng(k)
        q = "0,0,0,0" if k == 1 else "1,0,0,0"
        rows = [header] + [f"{i / 50:.3f},{','.join(f'{g:.5f}' for g in rng.normal(0, 0.01, 3))},0,0,9.81,{q}"
                           for i in range(200)]
        (tmp_path / f"trial{k}.csv").write_text("\n".join(rows) + "\n")
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(path=tmp_path))
    return load_scenario(path)


def test_a_trial_without_reference_is_warned_about_and_left_out(trials):
    plan = plan_scenario(trials)
    with pytest.warns(ReferenceWarning, match=r"source 'replay', trial 'trial1': the reference is invalid "
                                              r"for every scored sample") as caught:
        result = ScenarioResult(trials, plan, list(run_scenario(trials, plan=plan)))
    assert len(caught) == 1
    table = result.tables()[0]
    assert table.title.endswith("mean ± SD over 2 trials")
    assert ("warning: 1 trial(s) without a valid reference sample, left out of every mean: trial1"
            in table.notes)
    values = {(r["trial"], r["estimator"], r["metric"]): r["value"] for r in result.rows()}
    for target, metric, _, cells in table.rows:
        for est, cell in zip(table.columns, cells, strict=True):
            assert "(n=" not in cell  # every mean is over the 2 trials that count
            scored = [values[(t, est, metric)] for t in ("trial0", "trial2")]
            assert np.isnan(values[("trial1", est, metric)])
            mean = cell.partition("±")[0]
            assert float(mean) == pytest.approx(np.mean(scored), abs=0.006)


def test_a_partly_missing_value_shows_its_n():
    from fusionlab.analysis.results import _cell

    assert _cell([1.0, 2.0, float("nan")], "deg", 3) == "1.50±0.71 (n=2)"
    assert _cell([1.0, 2.0, 3.0], "deg", 3) == "2.00±1.00"
    assert _cell([float("nan")], "deg", 1) == "n/a"

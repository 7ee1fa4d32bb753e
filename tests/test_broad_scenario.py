"""The BROAD source, the '*' estimator list and per-group tables."""

from __future__ import annotations

import shutil

import pytest

from fusionlab.analysis.metrics import MetricValue
from fusionlab.analysis.results import ScenarioResult
from fusionlab.cli.main import main
from fusionlab.errors import InputDataError, ParameterError, ScenarioError
from fusionlab.registry import build_registry
from fusionlab.runner import RunOutcome, plan_scenario
from fusionlab.scenario import parse_scenario
from fusionlab.sources.broad_dataset import BroadDataset

from .fakes import FakePlugin


def test_broad_source_yields_sample_trials_with_groups():
    src = BroadDataset()
    names = [f.stem for f in src.files()]
    assert names == ["02_undisturbed_slow_rotation_B", "07_undisturbed_fast_rotation_B",
                     "11_undisturbed_slow_translation_B", "32_disturbed_attached_magnet_1cm"]
    assert src.count([]) == 4
    only = BroadDataset(groups=["translation"])
    rec = next(iter(only.recordings([])))
    assert rec.name == "11_undisturbed_slow_translation_B"
    assert {"undisturbed", "translation", "slow"} <= set(rec.meta["groups"])
    assert rec.static_samples == round(rec.rate)


def test_broad_source_errors_name_the_directory(tmp_path):
    with pytest.raises(InputDataError, match="not found"):
        BroadDataset(path=str(tmp_path / "nope")).files()
    with pytest.raises(InputDataError, match="no BROAD trials"):
        BroadDataset(path=str(tmp_path)).files()
    with pytest.raises(InputDataError, match="trials not found: 99_x"):
        BroadDataset(trials=["99_x"]).files()


def test_full_copy_directory_is_read_with_its_trials_json(tmp_path):
    (src_dir,) = BroadDataset().directories()
    data = tmp_path / "data_hdf5"
    data.mkdir()
    shutil.copy(src_dir / "07_undisturbed_fast_rotation_B.hdf5", data)
    (tmp_path / "trials.json").write_text(
        '{"trials": {"07_undisturbed_fast_rotation_B": {"groups": ["all_trials", "custom"]}}}')
    rec = next(iter(BroadDataset(path=str(data)).recordings([])))
    assert rec.meta["groups"] == ["all_trials", "custom"]


def test_several_directories_are_read_together_and_a_trial_in_two_is_an_error(tmp_path):
    (src_dir,) = BroadDataset().directories()
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    shutil.copy(src_dir / "11_undisturbed_slow_translation_B.hdf5", a)
    shutil.copy(src_dir / "02_undisturbed_slow_rotation_B.hdf5", b)
    (b / "trials.json").write_text(
        '{"trials": {"02_undisturbed_slow_rotation_B": {"groups": ["all_trials", "mine"]}}}')
    both = BroadDataset(path=[str(a), str(b)])
    assert [f.stem for f in both.files()] == ["02_undisturbed_slow_rotation_B",
                                             "11_undisturbed_slow_translation_B"]
    groups = {rec.name: rec.meta["groups"] for rec in both.recordings([])}
    assert groups["02_undisturbed_slow_rotation_B"] == ["all_trials", "mine"]  # b's own file
    assert "translation" in groups["11_undisturbed_slow_translation_B"]  # the shipped one
    assert both.count([]) == 2
    shutil.copy(src_dir / "02_undisturbed_slow_rotation_B.hdf5", a)
    with pytest.raises(InputDataError, match="is in two of the directories") as err:
        BroadDataset(path=[str(a), str(b)]).files()
    assert str(a) in str(err.value) and str(b) in str(err.value)
    with pytest.raises(InputDataError, match="not found"):
        BroadDataset(path=[str(a), str(tmp_path / "nope")]).files()
    for bad in ([], [str(a), 3], 5):
        with pytest.raises(ParameterError, match="path"):
            BroadDataset(path=bad)


def test_data_option_takes_several_directories(tmp_path, capsys):
    (src_dir,) = BroadDataset().directories()
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    shutil.copy(src_dir / "11_undisturbed_slow_translation_B.hdf5", a)
    shutil.copy(src_dir / "02_undisturbed_slow_rotation_B.hdf5", b)
    scenario = tmp_path / "s.toml"
    scenario.write_text('[scenario]\ninitial_orientation = "static"\n[[sources]]\nname = "broad"\n'
                        '[[estimators]]\nname = "strapdown"\n[metrics]\ninclude = ["rms_inclination"]\n')
    out = tmp_path / "out"
    assert main(["compare", str(scenario), "--data", str(a), str(b), "--out", str(out),
                 "--quiet"]) == 0
    text = (out / "results.csv").read_text(encoding="utf-8")
    assert "02_undisturbed_slow_rotation_B" in text and "11_undisturbed_slow_translation_B" in text
    # a source that reads one path refuses several
    replay = tmp_path / "r.toml"
    replay.write_text('[[sources]]\nname = "replay"\nparams = { path = "x.npz" }\n'
                      '[[estimators]]\nname = "strapdown"\n')
    assert main(["compare", str(replay), "--data", str(a), str(b)]) == 2
    assert "reads one path" in capsys.readouterr().err


def test_star_expands_to_every_estimator_with_6d_and_9d():
    reg = build_registry(autoload=False)
    sc = parse_scenario({"sources": [{"name": "broad"}], "estimators": [{"name": "*"}]}, registry=reg)
    labels = [e.label for e in sc.estimators]
    assert "zhou-hu-kf" in labels and "strapdown" in labels
    assert "ahrs-madgwick 6D" in labels and "ahrs-madgwick 9D" in labels
    nine = next(e for e in sc.estimators if e.label == "ahrs-ekf 9D")
    assert nine.params == {"use_magnetometer": True}
    with pytest.raises(ScenarioError, match="params"):
        parse_scenario({"sources": [{"name": "broad"}], "estimators": [{"name": "*", "params": {}}]},
                       registry=reg)


def test_group_table_averages_trials_of_each_group():
    reg = build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])
    sc = parse_scenario({"sources": [{"name": "still", "label": "s"}],
                         "estimators": [{"name": "frozen", "label": "A"}]}, registry=reg)
    plan = plan_scenario(sc, reg)

    def run(rep, trial, groups, value):
        return RunOutcome("s", trial, rep, None, "A",
                          (MetricValue("imu", "rms_inclination", value, "deg"),), groups=groups)

    result = ScenarioResult(sc, plan, [run(0, "t1", ("all", "slow"), 1.0), run(1, "t2", ("all", "fast"), 3.0),
                                       run(2, "t3", ("all", "fast"), 5.0)])
    table = result.tables()[0]
    cells = {row[1]: row[3][0] for row in table.rows}
    assert cells == {"all (3)": "3.00", "slow (1)": "1.00", "fast (2)": "4.00"}


def test_data_option_needs_a_file_source(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text('[[sources]]\nname = "synthetic-arm"\n[[estimators]]\nname = "strapdown"\n')
    assert main(["compare", str(scenario), "--data", str(tmp_path)]) == 2
    assert "no source of this scenario reads files" in capsys.readouterr().err


def test_mat_trials_are_read_too(tmp_path):
    from pathlib import Path

    import numpy as np

    excerpt = Path(__file__).parent / "data" / "replay" / "broad_02_excerpt.mat"
    shutil.copy(excerpt, tmp_path / "02_undisturbed_slow_rotation_B.mat")
    rec = next(iter(BroadDataset(path=str(tmp_path), static_duration=0.5).recordings([])))
    assert rec.name and rec.sensors["imu"].gyr.shape[1] == 3
    assert rec.meta["groups"][:2] == ["all_trials", "undisturbed"]
    assert np.isfinite(rec.sensors["imu"].acc).all()

"""The joint-constraint scenarios: scenarios/joint_constraints.toml (simulated) and the
template for a lab's optical recordings, run on a simulated lab folder."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from fusionlab.cli.main import main
from fusionlab.scenario import load_scenario
from fusionlab.sources.synthetic.lab import SyntheticLabSource

ROOT = Path(__file__).resolve().parents[1]
SIMULATED = ROOT / "scenarios" / "joint_constraints.toml"
TEMPLATE = ROOT / "scenarios" / "templates" / "optical_lab_constraints.toml"


def test_the_simulated_scenario_compares_every_filter_alone_and_constrained():
    sc = load_scenario(SIMULATED)
    filters = ["zhou-hu-kf", "madgwick", "mahony", "ekf"]
    labels = [e.label for e in sc.estimators]
    chains = ("", " + 2dof-heading", " + ball-joint-acc", " + ball-joint-acc + 2dof-heading")
    assert labels == [f + c for f in filters for c in chains]
    for source in sc.sources:
        assert source.params["sensor_model"] == "mtx" and source.params["trunk_sensor"]
        assert source.params["duration"] - 2.0 >= 60.0  # 60 s after the still start


@pytest.fixture(scope="module")
def lab_folder(tmp_path_factory):
    """Two simulated 60 s trials of the drinking task with a moving trunk (MTx errors), as a
    lab keeps them."""
    folder = tmp_path_factory.mktemp("lab")
    lab = SyntheticLabSource(arm={"motion": "drink", "duration": 62.0, "trunk_motion_deg": 10.0,
                                  "trunk_sensor": True})
    for i, seed in enumerate((31, 32)):
        lab.write(lab.session(seed, i), folder)
    return folder


def test_the_lab_template_runs_on_a_lab_folder_and_corrects_the_elbow(lab_folder, tmp_path, capsys):
    out = tmp_path / "out"
    text = TEMPLATE.read_text()
    one = tmp_path / "one.toml"  # the KF alone, to keep the test short
    one.write_text(text.replace('[[estimators]]\nlabel = "madgwick"\nname = "ahrs-madgwick"\n\n', "")
                   .replace('[[estimators]]\nlabel = "mahony"\nname = "ahrs-mahony"\n\n', "")
                   .replace('[[estimators]]\nlabel = "ekf"\nname = "ahrs-ekf"\n\n', ""))
    code = main(["compare", str(one), "--data", str(lab_folder), "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "Traceback" not in printed and "failed" not in printed
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    value = {}
    for r in rows:
        if r["target"] == "elbow" and r["metric"] == "rms_relative_heading":
            value.setdefault(r["estimator"], []).append(float(r["value"]))
    assert set(value) == {"zhou-hu-kf", "zhou-hu-kf + 2dof-heading"}
    assert len(value["zhou-hu-kf"]) == 2
    # 1.9° and 2.3° alone, 0.9° and 1.2° corrected, measured
    assert max(value["zhou-hu-kf + 2dof-heading"]) < min(value["zhou-hu-kf"]), value
    assert load_scenario(TEMPLATE).estimators  # the template itself validates


def test_the_lab_templates_shoulder_chain_validates_once_uncommented(tmp_path):
    """The template's commented ball-joint-acc entries, uncommented as its comment says,
    give every filter alone, with the elbow, the shoulder, and both."""
    text = TEMPLATE.read_text()
    block = '# [[constraints]]\n# name = "ball-joint-acc"\n#\n# [[constraints]]\n# name = "2dof-heading"\n' \
            '# after = "ball-joint-acc"\n'
    assert block in text
    path = tmp_path / "shoulder.toml"
    path.write_text(text.replace(block, "\n".join(line[2:] for line in block.splitlines()) + "\n"))
    labels = [e.label for e in load_scenario(path).estimators]
    assert labels[:4] == ["zhou-hu-kf", "zhou-hu-kf + 2dof-heading", "zhou-hu-kf + ball-joint-acc",
                          "zhou-hu-kf + ball-joint-acc + 2dof-heading"]
    assert len(labels) == 16

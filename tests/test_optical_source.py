"""The optical source: a folder of trials paired by name, bad input reported per trial, scored."""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from fusionlab.analysis.results import ScenarioResult
from fusionlab.cli.main import main
from fusionlab.errors import ScenarioError
from fusionlab.optical.markers import to_z_up
from fusionlab.recording import ImuData
from fusionlab.recording_io import load_recording, save_recording
from fusionlab.runner import plan_scenario, run_scenario
from fusionlab.scenario import load_scenario, parse_scenario
from fusionlab.sources.base import FailedTrial
from fusionlab.sources.optical import OpticalSource
from fusionlab.sources.synthetic.lab import DEFAULT_MAP, SyntheticLabSource

TEMPLATE = Path(__file__).resolve().parents[1] / "scenarios" / "templates" / "optical_lab.toml"
ARM = {"motion": "drink", "duration": 14.0, "trunk_motion_deg": 10.0, "trunk_sensor": True}


@pytest.fixture(scope="module")
def lab_folder(tmp_path_factory):
    """Two simulated trials as a lab keeps them: drink_rep00/01.c3d + .npz."""
    folder = tmp_path_factory.mktemp("lab")
    lab = SyntheticLabSource(arm=ARM)
    for i, seed in enumerate((21, 22)):
        lab.write(lab.session(seed, i), folder)
    return folder


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _source(folder, **kw):
    return OpticalSource(path=str(folder), segments=DEFAULT_MAP["segments"], joints=DEFAULT_MAP["joints"],
                         static_seconds=2.0, **kw)


def test_a_folder_pairs_marker_and_imu_files_by_trial_name(lab_folder):
    src = _source(lab_folder)
    assert [t for t, _, _ in src.trial_files()] == ["drink_rep00", "drink_rep01"]
    assert src.count([0]) == 2
    rec = next(src.recordings([0]))
    assert rec.name == "drink_rep00" and rec.rate == 25.0 and rec.static_samples == 50
    assert {s: imu.placement.segment for s, imu in rec.sensors.items()} == {
        "trunk": "trunk", "upper_arm": "upper_arm", "forearm": "forearm"}
    assert set(rec.truth.segment_orientations) == {"trunk", "upper_arm", "forearm"}
    assert set(rec.truth.joint_positions) == {"shoulder", "elbow", "wrist"}
    assert rec.meta["position_origin"] == "shoulder" and rec.meta["calibration_window"] == [0, 125]
    ref = rec.meta["reference"]
    assert abs(ref["clock_offset_s"] - 0.037) < 0.04 and ref["sync_correlation"] > 0.8
    assert ref["joints"]["shoulder"]["method"] == "score" and ref["gaps"]["RELL"] > 0
    assert rec.meta["segment_lengths"]["upper_arm"] == pytest.approx(0.30, abs=0.002)


def _break(folder: Path, trial: str, how: str) -> None:
    npz = folder / f"{trial}.npz"
    if how == "no imu":
        npz.unlink()
    elif how == "late clock":  # the IMU file of another day: no overlap with the markers
        rec = load_recording(npz)
        late = {k: ImuData(v.time + 3600.0, v.gyr, v.acc, v.mag, v.placement) for k, v in rec.sensors.items()}
        save_recording(dataclasses.replace(rec, sensors=late), npz)


@pytest.mark.parametrize("how, segments, joints, message", [
    ("map", {**DEFAULT_MAP["segments"], "forearm": {"sensor": "forearm", "cluster": ["RFA1", "RFA2", "RFA3", "RFA5"]}},
     None, r"drink_rep00.c3d: no marker 'RFA5' \(named in segments.forearm.cluster\[3\]\) in the file"),
    ("map", None, {**DEFAULT_MAP["joints"], "wrist": {"method": "midpoint", "markers": ["RWRA", "RWRC"]}},
     r"drink_rep00.c3d: no marker 'RWRC' \(named in joints.wrist.markers\[1\]\)"),
    ("map", {**DEFAULT_MAP["segments"], "forearm": {"sensor": "forearm_imu", "cluster": ["RFA1", "RFA2", "RFA3"]}},
     None, r"no sensor 'forearm_imu' \(named in segments.forearm.sensor\) in the IMU file"),
    ("late clock", None, None, r"drink_rep00.c3d \+ drink_rep00.npz: no overlap between the two clocks"),
    ("no imu", None, None, r"drink_rep00.c3d: trial 'drink_rep00' has no IMU file 'drink_rep00.npz'"),
])
def test_bad_input_names_the_file_and_the_entry_and_spares_the_other_trials(
        lab_folder, tmp_path, how, segments, joints, message):
    folder = _copy(lab_folder, tmp_path / "trials")
    if how != "map":
        _break(folder, "drink_rep00", how)
    src = OpticalSource(path=str(folder), segments=segments or DEFAULT_MAP["segments"],
                        joints=joints or DEFAULT_MAP["joints"])
    items = list(src.trials([0]))
    if how == "map":  # a map error hits every trial of the folder
        assert all(isinstance(i, FailedTrial) for i in items)
    else:
        assert isinstance(items[0], FailedTrial) and not isinstance(items[1], FailedTrial)
    assert re.search(message, items[0].reason), items[0].reason


def test_a_cluster_of_two_markers_is_refused_when_the_scenario_loads(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(TEMPLATE.read_text().replace('cluster = ["RFA1", "RFA2", "RFA3", "RFA4"]',
                                              'cluster = ["RFA1", "RFA2"]'))
    with pytest.raises(ScenarioError, match="segments.forearm.cluster must name at least 3 markers") as info:
        load_scenario(f)
    assert info.value.where == f"{f}: sources[0].params"


def test_a_bad_trial_is_a_failed_run_and_the_comparison_goes_on(lab_folder, tmp_path, capsys):
    folder = _copy(lab_folder, tmp_path / "trials")
    _break(folder, "drink_rep01", "late clock")
    doc = {
        "scenario": {"name": "lab", "initial_orientation": "static"},
        "sources": [{"name": "optical", "label": "lab", "params": {
            "path": str(folder), "static_seconds": 2.0, **DEFAULT_MAP}}],
        "estimators": [{"name": "zhou-hu-kf"}],
        "body_model": {"name": "upper-limb", "params": {"trunk": True}},
    }
    sc = parse_scenario(doc)
    plan = plan_scenario(sc)
    result = ScenarioResult(sc, plan, list(run_scenario(sc, plan=plan)))
    ok, bad = result.outcomes
    assert ok.ok and ok.trial == "drink_rep00"
    assert not bad.ok and bad.trial == "drink_rep01" and "no overlap between the two clocks" in bad.error
    notes = " ".join(result.tables()[0].notes)
    assert "failed in 1 of 2 runs" in notes and "drink_rep01.c3d" in notes
    assert "calibration window only" in notes  # segment_calibration "auto": the window, not the trial


@pytest.mark.slow
def test_the_template_scores_every_estimator_per_trial_on_a_lab_folder(lab_folder, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["compare", str(TEMPLATE), "--data", str(lab_folder), "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "Traceback" not in text and "failed" not in text
    sc = load_scenario(TEMPLATE)
    rows = (out / "results.csv").read_text().splitlines()
    header = rows[0].split(",")
    trials = {r.split(",")[header.index("trial")] for r in rows[1:]}
    estimators = {r.split(",")[header.index("estimator")] for r in rows[1:]}
    assert trials == {"drink_rep00", "drink_rep01"}
    assert estimators == {e.label for e in sc.estimators}
    for target in ("elbow", "wrist", "elbow_in_trunk", "wrist_in_trunk"):
        assert any(f",{target},rms_position," in r for r in rows)
    assert "elbow in trunk" in text and "clock_offset" in text


def test_marker_csv_with_dropped_frames_and_a_y_up_lab(tmp_path):
    lab = SyntheticLabSource(arm=ARM, lab={"marker_format": "csv", "dropped_frames": 0.02})
    session = lab.session(5, 0)
    # a lab whose frame has y up: write the simulated z-up markers in it
    r = to_z_up(np.eye(3), "y").T  # p_z_up = r p_y_up
    y_up = dataclasses.replace(session.markers, positions=session.markers.positions @ r)
    lab.write(dataclasses.replace(session, markers=y_up), tmp_path, seed=5)
    src = OpticalSource(path=str(tmp_path), markers="*_markers.csv", imu="{trial}.npz", lab_up="y",
                        static_seconds=2.0, **DEFAULT_MAP)
    rec = next(src.recordings([0]))
    ref = rec.meta["reference"]
    assert ref["dropped_frames"] > 0 and abs(ref["clock_offset_s"] - 0.037) < 0.04
    truth = lab.true_reference(session)
    e = np.linalg.norm(rec.truth.joint_positions["elbow"] - truth.joint_positions["elbow"], axis=1)
    assert np.sqrt(np.nanmean(e**2)) < 0.003  # the y-up lab came back z-up


def test_the_optical_source_passes_the_source_conformance_kit(lab_folder):
    from fusionlab.testing import check_source

    check_source(lambda: _source(lab_folder), [0, 1])


def test_a_trunk_cluster_without_a_trunk_imu_still_gives_trunk_frame_positions(lab_folder):
    from fusionlab.estimators.zhou_hu import ZhouHuKF
    from fusionlab.kinematics.upper_limb import UpperLimb
    from fusionlab.runner import estimate_sensors, evaluate_run

    segments = {**DEFAULT_MAP["segments"], "trunk": {"cluster": ["CLAV", "STRN", "C7", "T10"]}}
    src = OpticalSource(path=str(lab_folder), segments=segments, joints=DEFAULT_MAP["joints"], static_seconds=2.0)
    rec = next(src.recordings([0]))
    assert set(rec.sensors) == {"upper_arm", "forearm"} and "trunk" in rec.truth.segment_orientations
    q = estimate_sensors(ZhouHuKF(), rec, "static")
    m = {(x.target, x.metric): x.value for x in evaluate_run(rec, q, UpperLimb(trunk=True))}
    # the trunk is held at its calibrated orientation: its error is the trunk's own motion
    assert m[("trunk", "rms_total")] > 3.0
    assert np.isfinite(m[("elbow_in_trunk", "rms_position")]) and np.isfinite(m[("elbow", "rms_position")])


def test_bad_input_on_the_command_line_is_a_message_not_a_traceback(lab_folder, tmp_path, capsys):
    two = tmp_path / "two.toml"
    text = TEMPLATE.read_text().replace('name = "*"', 'name = "zhou-hu-kf"')
    two.write_text(text.replace('cluster = ["RFA1", "RFA2", "RFA3", "RFA4"]', 'cluster = ["RFA1", "RFA2"]'))
    assert main(["compare", str(two), "--data", str(lab_folder), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"{two}: sources[0].params: segments.forearm.cluster must name at least 3 markers" in err
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(text.replace('markers = ["RELL", "RELM"]', 'markers = ["RELL", "RELX"]'))
    assert main(["compare", str(unknown), "--data", str(lab_folder), "--quiet"]) == 1  # failed everywhere
    captured = capsys.readouterr()
    out = " ".join((captured.out + captured.err).split())  # the console wraps long notes
    assert "drink_rep00.c3d: no marker 'RELX' (named in joints.elbow.markers[1]) in the file" in out
    assert "Traceback" not in out

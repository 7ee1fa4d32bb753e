"""Traces reproduce the runner's numbers, and the figures chosen for a scenario plot them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fusionlab import figures
from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.analysis.results import ScenarioResult
from fusionlab.analysis.traces import representative_sources, trace_scenario, trace_trial
from fusionlab.errors import ParameterError
from fusionlab.figures.scenario import (
    render_scenario_figures,
    result_figures,
    scenario_figures,
    trace_figures,
    write_figures,
)
from fusionlab.registry import build_registry
from fusionlab.runner import plan_scenario, repetition_seed, run_scenario
from fusionlab.scenario import parse_scenario
from fusionlab.scenario.model import ComponentSpec

from .fakes import FakePlugin

ELEVATION = {"motion": "elevation", "amplitude_deg": 70.0, "duration": 4.0, "rate": 25.0}
ARM = {
    "scenario": {"name": "tiny-arm", "repetitions": 2, "seed": 21},
    "sources": [{"name": "synthetic-arm", "label": "elevation", "params": ELEVATION},
                {"name": "synthetic-arm", "label": "flexion",
                 "params": {"motion": "flexion_extension", "duration": 4.0, "rate": 25.0}}],
    "estimators": [{"name": "zhou-hu-kf", "label": "kf"}, {"name": "strapdown", "label": "strapdown"}],
    "body_model": {"name": "upper-limb"},
}


def _run(doc, registry=None):
    sc = parse_scenario(doc, registry=registry)
    plan = plan_scenario(sc, registry)
    return sc, ScenarioResult(sc, plan, list(run_scenario(sc, registry=registry, plan=plan)))


def _values(result, source, repetition, estimator):
    return {(m.target, m.metric): m.value for o in result.outcomes
            if (o.source, o.repetition, o.estimator) == (source, repetition, estimator) for m in o.metrics}


@pytest.fixture(scope="module")
def arm():
    sc, result = _run(ARM)
    traces = trace_scenario(sc, plan=result.plan)
    return sc, result, traces


# -- traces ---------------------------------------------------------------------------------


def test_trace_reproduces_the_runs_metrics(arm):
    _sc, result, traces = arm
    assert [t.source for t in traces] == ["elevation", "flexion"]
    for trace in traces:
        assert trace.repetition == 0 and trace.seed == repetition_seed(21, 0)
        for label, e in trace.estimators.items():
            assert e.ok and e.body_model == "upper-limb"
            run = _values(result, trace.source, 0, label)
            np.testing.assert_equal({(m.target, m.metric): m.value for m in e.metrics}, run)
    # recomputed from the trace's arrays, independently of evaluate_arm
    trace = traces[0]
    rec, kf = trace.recording, trace.estimators["kf"]
    scored = trace.scored
    assert scored.sum() == rec.n_samples - rec.static_samples == 50
    err = kf.pose.joint_positions["wrist"] - rec.truth.joint_positions["wrist"]
    rms = np.sqrt(np.mean(np.sum(err[scored] ** 2, axis=1)))
    run = _values(result, "elevation", 0, "kf")
    assert rms == pytest.approx(run[("wrist", "rms_position")], rel=1e-12)
    q_err = quat.multiply(kf.pose.segment_orientations["forearm"],
                          quat.conjugate(rec.truth.segment_orientations["forearm"]))
    incl = 2 * np.arccos(np.clip(np.sqrt(q_err[:, 0] ** 2 + q_err[:, 3] ** 2), 0, 1))
    assert np.degrees(np.sqrt(np.mean(incl[scored] ** 2))) == pytest.approx(
        run[("forearm", "rms_inclination")], rel=1e-9)


def test_trace_of_another_repetition_is_that_repetition(arm):
    sc, result, _ = arm
    trace = trace_trial(sc, "flexion", 1, plan=result.plan)
    assert trace.seed == repetition_seed(21, 1) and trace.recording.name.endswith("rep01")
    for label, e in trace.estimators.items():
        np.testing.assert_equal({(m.target, m.metric): m.value for m in e.metrics},
                                _values(result, "flexion", 1, label))
    assert _values(result, "flexion", 1, "kf") != _values(result, "flexion", 0, "kf")


def test_trace_names_bad_requests(arm):
    sc, result, _ = arm
    with pytest.raises(ParameterError, match="no source labelled 'elevaton'") as exc:
        trace_trial(sc, "elevaton", plan=result.plan)
    assert "elevation" in exc.value.hint
    with pytest.raises(ParameterError, match="repetition 2 is out of range"):
        trace_trial(sc, "elevation", 2, plan=result.plan)
    with pytest.raises(ParameterError, match="no estimator labelled 'ekf'"):
        trace_trial(sc, estimators=["ekf"], plan=result.plan)


def test_trace_uses_an_estimators_own_body_model(arm):
    sc, result, _ = arm
    long_arm = ComponentSpec("body_model", "upper-limb", "long", {"upper_arm_length": 0.40})
    kf = replace(sc.estimators[0], body_model=long_arm)
    sc2 = replace(sc, estimators=(kf, sc.estimators[1]))
    trace = trace_trial(sc2, "elevation", plan=result.plan)
    elbow = {k: np.linalg.norm(e.pose.joint_positions["elbow"], axis=1) for k, e in trace.estimators.items()}
    assert trace.estimators["kf"].body_model == "long"
    np.testing.assert_allclose(elbow["kf"], 0.40, rtol=1e-9)
    np.testing.assert_allclose(elbow["strapdown"], 0.30, rtol=1e-9)


def test_a_failing_estimator_is_kept_with_the_runners_reason():
    reg = build_registry(autoload=False, extra_plugins=[("fake", FakePlugin())])
    doc = {"scenario": {"name": "still", "repetitions": 2, "seed": 3},
           "sources": [{"name": "still", "label": "s"}],
           "estimators": [{"name": "frozen", "label": "ok"}, {"name": "exploding", "label": "bad"}]}
    sc, result = _run(doc, reg)
    trace = trace_trial(sc, registry=reg, plan=result.plan)
    bad = next(o for o in result.outcomes if o.estimator == "bad" and o.repetition == 0)
    assert not trace.estimators["bad"].ok and trace.estimators["bad"].error == bad.error
    assert list(trace.ok()) == ["ok"]
    figs = trace_figures(trace)
    assert [f.stem for f in figs] == ["orientation__s__imu"]
    assert figs[0].figure.keys() == ["time", "truth", "estimate/ok"]


# -- figures from traces -------------------------------------------------------------------


def test_figures_chosen_for_an_arm_scenario(arm, tmp_path):
    sc, result, traces = arm
    figs = scenario_figures(sc, result, traces)
    stems = [f.stem for f in figs]
    per_source = ["orientation__{s}__upper_arm", "orientation__{s}__forearm", "trajectories__{s}",
                  "position_error_histogram__{s}"]
    bars = ["errors_position__{s}", "errors_angle__{s}"]
    assert stems == ([p.format(s="elevation") for p in per_source] + [p.format(s="flexion") for p in per_source]
                     + [p.format(s=s) for s in ("elevation", "flexion") for p in bars])
    paths = write_figures(figs, tmp_path)
    assert [p.name for p in paths] == [f"{s}.png" for s in stems]
    assert all(p.read_bytes()[:8] == figures.PNG_SIGNATURE for p in paths)
    # the same scenario chooses the same files again
    assert [f.stem for f in scenario_figures(sc, result, traces)] == stems


@pytest.mark.timing  # a process pool
def test_figures_built_by_pool_workers_are_the_same_files(arm, tmp_path):
    from fusionlab.executors import ProcessExecutor

    sc, result, traces = arm
    here = render_scenario_figures(sc, result, tmp_path / "here")
    with ProcessExecutor(2) as ex:
        there = render_scenario_figures(sc, result, tmp_path / "pool", executor=ex)
    # the files and descriptions scenario_figures chooses, in its order
    chosen = scenario_figures(sc, result, traces)
    assert [(f.stem, f.kind, f.caption, f.source) for f in here] == [
        (f.stem, f.kind, f.caption, f.source) for f in chosen]
    assert [(f.stem, f.kind, f.caption, f.source) for f in there] == [
        (f.stem, f.kind, f.caption, f.source) for f in here]
    assert [f.path for f in here] == [tmp_path / "here" / f"{f.stem}.png" for f in chosen]
    assert all(a.path.read_bytes() == b.path.read_bytes() for a, b in zip(here, there, strict=True))
    assert sorted(p.name for p in (tmp_path / "pool").iterdir()) == sorted(f"{f.stem}.png" for f in chosen)


def test_two_labels_with_one_stem_keep_their_files_apart(tmp_path):
    doc = {**ARM, "sources": [{"name": "synthetic-arm", "label": "a b", "params": ELEVATION},
                              {"name": "synthetic-arm", "label": "a_b", "params": ELEVATION}],
           "scenario": {"name": "stems", "repetitions": 1, "seed": 3}}
    sc, result = _run(doc)
    files = render_scenario_figures(sc, result, tmp_path)
    assert "trajectories__a_b__1" in [f.stem for f in files] and "trajectories__a_b__2" in [f.stem for f in files]
    assert len({f.path for f in files}) == len(files) and all(f.path.is_file() for f in files)
    assert {f.source for f in files if f.stem == "trajectories__a_b__2"} == {"a_b"}


def test_orientation_figure_plots_the_traces_segments(arm):
    _sc, _, traces = arm
    trace = traces[0]
    fd = next(f for f in trace_figures(trace) if f.stem == "orientation__elevation__upper_arm").figure
    truth = trace.recording.truth.segment_orientations["upper_arm"]
    ref = trace.estimators["kf"].reference["upper_arm"]
    np.testing.assert_array_equal(fd["time"], trace.recording.time)
    np.testing.assert_allclose(fd["truth"], np.degrees(metrics.euler_angles(truth, ref)))
    for label, e in trace.estimators.items():
        np.testing.assert_allclose(fd[f"estimate/{label}"],
                                   np.degrees(metrics.euler_angles(e.pose.segment_orientations["upper_arm"], ref)))
    assert fd["truth"][:, 1].min() == pytest.approx(-70.0, abs=1.0)  # the elevation, as a pitch


def test_trajectories_and_histograms_are_the_traces_pose(arm):
    _sc, _, traces = arm
    trace = traces[1]
    figs = {f.kind: f.figure for f in trace_figures(trace, baseline="strapdown")}
    fd = figs["joint_trajectories"]
    for j in ("elbow", "wrist"):
        np.testing.assert_array_equal(fd[f"truth/{j}"], trace.recording.truth.joint_positions[j])
        for label, e in trace.estimators.items():
            np.testing.assert_array_equal(fd[f"estimate/{label}/{j}"], e.pose.joint_positions[j])
    hist = figs["error_histograms"]
    scored = trace.scored
    pose = trace.estimators["strapdown"].pose  # the baseline asked for
    for j in ("elbow", "wrist"):
        e = np.linalg.norm(pose.joint_positions[j] - trace.recording.truth.joint_positions[j], axis=1)[scored]
        assert hist[f"{j}/counts"].sum() == scored.sum() == 50
        np.testing.assert_array_equal(hist[f"{j}/counts"], np.histogram(e, bins=hist["edges"])[0])
        assert float(hist[f"{j}/mean"]) == pytest.approx(e.mean())


def test_orientation_only_figure_shows_errors_against_an_aligned_reference():
    doc = {"scenario": {"name": "aligned", "repetitions": 1, "seed": 2, "reference_alignment": "heading"},
           "sources": [{"name": "synthetic-arm", "label": "flex",
                        "params": {"motion": "flexion_extension", "duration": 4.0}}],
           "estimators": [{"name": "zhou-hu-kf", "label": "kf"}]}
    sc, result = _run(doc)
    trace = trace_trial(sc, plan=result.plan)
    kf = trace.estimators["kf"]
    run = _values(result, "flex", 0, "kf")
    np.testing.assert_equal({(m.target, m.metric): m.value for m in kf.metrics}, run)
    assert kf.truth is not trace.recording.truth
    fd = next(f for f in trace_figures(trace) if f.stem == "orientation__flex__forearm").figure
    q_ref = trace.recording.truth.sensor_orientations["forearm"]
    np.testing.assert_allclose(fd["truth"], np.degrees(metrics.euler_angles(q_ref)))
    # the drawn estimate keeps the error the estimate has against its aligned reference
    drawn = quat.from_euler_zyx(np.radians(fd["estimate/kf"]))
    scored_error = metrics.total_angle_error(kf.sensor_orientations["forearm"],
                                             kf.truth.sensor_orientations["forearm"])
    np.testing.assert_allclose(metrics.total_angle_error(drawn, q_ref), scored_error, atol=1e-9)
    assert np.degrees(np.sqrt(np.mean(scored_error[trace.scored] ** 2))) == pytest.approx(
        run[("forearm", "rms_total")], rel=1e-9)


# -- figures from the result rows ----------------------------------------------------------


def test_error_bars_are_the_mean_and_sd_of_the_rows(arm):
    sc, result, _ = arm
    rows = result.rows()
    figs = {f.stem: f for f in result_figures(sc, result)}
    fd = figs["errors_position__flexion"].figure
    assert list(fd["groups"]) == ["kf", "strapdown"]
    checked = 0
    for panel in ("RMS position error per axis", "RMS position error (3D)", "position drift", "ΔD/D"):
        for c, (t, m) in enumerate(zip(fd[f"{panel}/targets"], fd[f"{panel}/metrics"], strict=True)):
            for g, est in enumerate(fd["groups"]):
                v = [r["value"] for r in rows if (r["source"], r["estimator"], r["target"], r["metric"])
                     == ("flexion", est, t, m)]
                assert len(v) == 2 == fd[f"{panel}/n"][c, g]
                assert fd[f"{panel}/mean"][c, g] == pytest.approx(np.mean(v), rel=1e-12)
                assert fd[f"{panel}/sd"][c, g] == pytest.approx(np.std(v, ddof=1), rel=1e-12)
                checked += 1
    assert checked == 2 * (6 + 2 + 2 + 2)
    assert list(figs["errors_position__flexion"].figure["RMS position error per axis/metrics"][:3]) == [
        "rms_position_x", "rms_position_y", "rms_position_z"]
    angles = figs["errors_angle__elevation"].figure
    assert list(angles["RMS ZYX angle error per axis/targets"]) == ["upper_arm"] * 3 + ["forearm"] * 3
    assert "2 repetition(s)" in figs["errors_angle__elevation"].caption


def test_conditions_compared_by_source_get_a_figure_per_estimator():
    doc = {**ARM, "scenario": {**ARM["scenario"], "paired": "sources"}, "estimators": ARM["estimators"][:1]}
    sc, result = _run(doc)
    figs = {f.stem: f.figure for f in result_figures(sc, result)}
    fd = figs["errors_position__by_source__kf"]
    assert list(fd["groups"]) == ["elevation", "flexion"]
    v = [r["value"] for r in result.rows() if (r["source"], r["target"], r["metric"])
         == ("flexion", "wrist", "drift_position")]
    i = list(fd["position drift/targets"]).index("wrist")
    assert fd["position drift/mean"][i, 1] == pytest.approx(np.mean(v))


def test_relative_displacement_against_a_swept_source_parameter():
    doc = {"scenario": {"name": "sweep", "repetitions": 2, "seed": 5},
           "sources": [{"name": "synthetic-arm", "label": "sin",
                        "params": {"motion": "sinusoid", "duration": 3.0, "amplitude_deg": 30.0}}],
           "sweeps": [{"target": "sources.sin", "param": "period", "values": [2.0, 4.0]}],
           "estimators": [{"name": "zhou-hu-kf", "label": "kf"}, {"name": "strapdown", "label": "sd"}],
           "body_model": {"name": "upper-limb"}}
    sc, result = _run(doc)
    assert representative_sources(sc) == ["sin [period=2.0]"]
    figs = {f.stem: f for f in result_figures(sc, result)}
    fd = figs["relative_displacement__sin__period"].figure
    np.testing.assert_array_equal(fd["x"], [2.0, 4.0])
    assert list(fd["groups"]) == ["kf", "sd"] and list(fd["targets"]) == ["elbow", "wrist"]
    assert str(fd["unit"]) == "%"
    rows = result.rows()
    for k, src in enumerate(["sin [period=2.0]", "sin [period=4.0]"]):
        for g, est in enumerate(["kf", "sd"]):
            v = [r["value"] for r in rows if (r["source"], r["estimator"], r["target"], r["metric"])
                 == (src, est, "wrist", "relative_displacement")]
            assert len(v) == 2 == fd["wrist/n"][k, g]
            assert fd["wrist/mean"][k, g] == pytest.approx(np.mean(v), rel=1e-12)
            assert fd["wrist/sd"][k, g] == pytest.approx(np.std(v, ddof=1), rel=1e-12)
    # the lines drawn go through those means
    ax = fd.figure.axes[1]
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), fd["wrist/mean"][:, 0])
    assert ax.get_xlabel() == "period (s)"  # the unit from the source's docstring
    assert "against period — source sin" in fd.figure.get_suptitle()


def test_no_relative_displacement_no_sweep_figure(arm):
    sc, result, _ = arm
    rows = [r for r in result.rows() if r["metric"] != "relative_displacement"]
    assert not [f for f in result_figures(sc, rows) if f.kind == "metric_against_parameter"]
    assert not [f for f in result_figures(sc, rows) if "ΔD/D/mean" in f.figure.data]


def test_relative_displacement_against_a_swept_estimator_parameter():
    # Table I's figure: ΔD/D against the angle-noise variance, one line per source
    doc = {"scenario": {"name": "t1", "repetitions": 2, "seed": 5},
           "sources": [{"name": "synthetic-arm", "label": "T=1s",
                        "params": {"motion": "sinusoid", "period": 1.0, "duration": 4.0, "sensor_model": "ideal"}},
                       {"name": "synthetic-arm", "label": "T=2s",
                        "params": {"motion": "sinusoid", "period": 2.0, "duration": 4.0, "sensor_model": "ideal"}}],
           "estimators": [{"name": "angle-noise", "label": "noise"}],
           "sweeps": [{"target": "estimators.noise", "param": "variance_deg2", "values": [0.0, 4.0]}],
           "body_model": {"name": "upper-limb"},
           "metrics": {"include": ["relative_displacement"]}}
    sc, result = _run(doc)
    figs = {f.stem: f for f in result_figures(sc, result)}
    fd = figs["relative_displacement__noise__variance_deg2"].figure
    np.testing.assert_array_equal(fd["x"], [0.0, 4.0])
    assert list(fd["groups"]) == ["T=1s", "T=2s"]
    rows = result.rows()
    for k, est in enumerate(["noise [variance_deg2=0.0]", "noise [variance_deg2=4.0]"]):
        for g, src in enumerate(["T=1s", "T=2s"]):
            v = [r["value"] for r in rows if (r["source"], r["estimator"], r["target"], r["metric"])
                 == (src, est, "elbow", "relative_displacement")]
            assert len(v) == 2
            assert fd["elbow/mean"][k, g] == pytest.approx(np.mean(v), rel=1e-12)
    assert fd["elbow/mean"][0, 0] == pytest.approx(0.0, abs=1e-9) and fd["elbow/mean"][1, 0] > 1.0


def test_every_figure_states_n(arm):
    import re

    sc, result, traces = arm
    figs = scenario_figures(sc, result, traces)
    assert {f.kind for f in figs} >= {"orientation_over_time", "joint_trajectories", "error_histograms",
                                       "error_bars"}
    for f in figs:
        titles = [f.figure.figure.get_suptitle()] + [ax.get_title() for ax in f.figure.figure.axes]
        assert any(re.search(r"\bn = \d", t) for t in titles), (f.stem, titles[0])


def test_joint_paths_of_many_estimators_go_on_pages_of_six():
    """Seven estimators: the paths of the first six on one page, the seventh on a second,
    each page with the truth and the positions of its own estimators."""
    names = ["zhou-hu-kf", "strapdown", "ahrs-madgwick", "ahrs-mahony", "ahrs-ekf", "ahrs-complementary"]
    doc = {**ARM, "sources": ARM["sources"][:1], "scenario": {**ARM["scenario"], "repetitions": 1},
           "estimators": [{"name": n, "label": n} for n in names]
           + [{"name": "zhou-hu-kf", "label": "kf-slow", "params": {"acc_noise": 0.08}}]}
    sc, _ = _run(doc)
    [trace] = trace_scenario(sc)
    pages = [f for f in trace_figures(trace, baseline="zhou-hu-kf") if f.kind == "joint_trajectories"]
    assert [f.stem for f in pages] == ["trajectories__elevation__1of2", "trajectories__elevation__2of2"]
    first, second = (sorted(k.split("/")[1] for k in p.figure.data if k.startswith("estimate/") and
                            k.endswith("/wrist")) for p in pages)
    assert first == sorted(names) and second == ["kf-slow"]
    assert "estimators 7–7 of 7" in pages[1].figure.figure.get_suptitle()
    np.testing.assert_array_equal(pages[1].figure["estimate/kf-slow/wrist"],
                                  trace.estimators["kf-slow"].pose.joint_positions["wrist"])

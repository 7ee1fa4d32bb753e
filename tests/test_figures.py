"""Paper-style figures: they render headless to PNG, and they plot exactly their data."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.container import BarContainer

from fusionlab import figures
from fusionlab.analysis import metrics
from fusionlab.analysis.results import ScenarioResult
from fusionlab.analysis.stats import bootstrap_mean_ci
from fusionlab.errors import InputDataError, ParameterError
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.upper_limb import UpperLimb
from fusionlab.runner import estimate_sensors, plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario
from fusionlab.sources.synthetic.source import SyntheticArmSource

MOTION = {"motion": "elevation", "amplitude_deg": 70.0, "duration": 6.0, "rate": 25.0}


@pytest.fixture(scope="module")
def run():
    """A 6 s simulated elevation through strapdown and the KF, then the arm model."""
    rec = next(SyntheticArmSource(**MOTION).recordings([3]))
    poses, sensors = {}, {}
    for label, est in (("strapdown", Strapdown()), ("zhou-hu-kf", ZhouHuKF())):
        q = estimate_sensors(est, rec, "static")
        body = UpperLimb()
        body.calibrate({s: v[: rec.static_samples] for s, v in q.items()})
        poses[label] = body.solve(q, rate=rec.rate)
        sensors[label] = q
    return rec, poses


def _assert_png(path, min_bytes=10_000):
    data = path.read_bytes()
    assert data[:8] == figures.PNG_SIGNATURE
    assert len(data) > min_bytes
    return data


# -- Fig. 3: orientation over time ------------------------------------------------------


def test_orientation_over_time_plots_the_metrics_euler_angles(run, tmp_path):
    rec, poses = run
    ref = UpperLimb().starting_orientations()["upper_arm"]
    q_true = rec.truth.segment_orientations["upper_arm"]
    est = {k: p.segment_orientations["upper_arm"] for k, p in poses.items()}
    fd = figures.orientation_over_time(rec.time, q_true, est, ref, motion="elevation",
                                       segment="upper arm")
    assert fd.name == "orientation_over_time"
    np.testing.assert_array_equal(fd["time"], rec.time)
    np.testing.assert_allclose(fd["truth"], np.degrees(metrics.euler_angles(q_true, ref)))
    for k, q in est.items():
        np.testing.assert_allclose(fd[f"estimate/{k}"], np.degrees(metrics.euler_angles(q, ref)))
    # the true elevation is a pitch about y from the starting pose, down to −70°
    assert fd["truth"][:, 1].min() == pytest.approx(-70.0, abs=0.5)
    assert np.abs(fd["truth"][:, [0, 2]]).max() < 1e-6
    # the lines drawn are those arrays: truth first, then the estimators in order
    axes = fd.figure.axes
    assert len(axes) == 3
    for i, ax in enumerate(axes):
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == ["truth", "strapdown", "zhou-hu-kf"]
        np.testing.assert_array_equal(lines[0].get_ydata(), fd["truth"][:, i])
        np.testing.assert_array_equal(lines[2].get_ydata(), fd["estimate/zhou-hu-kf"][:, i])
        assert "(°)" in ax.get_ylabel()
    assert axes[-1].get_xlabel() == "time (s)"
    title = fd.figure.get_suptitle()
    assert "elevation" in title and "ENU" in title and "starting pose" in title
    # data arrays cannot be changed behind the figure's back
    with pytest.raises(ValueError):
        fd["truth"][0, 0] = 1.0
    path = fd.save(tmp_path / "fig3")
    assert path.name == "fig3.png"
    first = _assert_png(path)
    # deterministic bytes: no time stamp in the file
    assert fd.save(tmp_path / "again.png").read_bytes() == first


def test_orientation_over_time_rejects_mismatched_shapes(run):
    rec, _ = run
    q = rec.truth.segment_orientations["upper_arm"]
    with pytest.raises(InputDataError, match="estimates\\['short'\\]"):
        figures.orientation_over_time(rec.time, q, {"short": q[:-1]})
    with pytest.raises(InputDataError, match="empty"):
        figures.orientation_over_time(rec.time, q, {})


def test_save_refuses_other_formats(run, tmp_path):
    rec, _ = run
    q = rec.truth.segment_orientations["forearm"]
    fd = figures.orientation_over_time(rec.time, q, {"truth copy": q})
    assert "absolute" in fd.figure.get_suptitle()  # no reference: angles of the frame in ENU
    with pytest.raises(ParameterError, match="PNG"):
        fd.save(tmp_path / "fig.pdf")


# -- Figs. 5/7/8: joint trajectories ----------------------------------------------------


def test_joint_trajectories_plot_the_inputs(run, tmp_path):
    rec, poses = run
    fd = figures.joint_trajectories(rec.time, rec.truth, poses, motion="elevation")
    # the truth's "shoulder" is not drawn: the default joints are elbow and wrist
    assert sorted(k for k in fd.data if k.startswith("truth/")) == ["truth/elbow", "truth/wrist"]
    for j in ("elbow", "wrist"):
        np.testing.assert_array_equal(fd[f"truth/{j}"], rec.truth.joint_positions[j])
        for k, p in poses.items():
            np.testing.assert_array_equal(fd[f"estimate/{k}/{j}"], p.joint_positions[j])
    # small multiples: 2 joints × 2 plane views in rows, one column per estimator
    axes = np.array(fd.figure.axes).reshape(4, 2)
    sagittal = axes[0, 0]
    assert sagittal.get_xlabel().startswith("x") and sagittal.get_ylabel().startswith("elbow, sagittal")
    truth_line, sd_line = sagittal.get_lines()[:2]
    np.testing.assert_array_equal(truth_line.get_xdata(), rec.truth.joint_positions["elbow"][:, 0])
    np.testing.assert_array_equal(truth_line.get_ydata(), rec.truth.joint_positions["elbow"][:, 2])
    np.testing.assert_array_equal(sd_line.get_ydata(), poses["strapdown"].joint_positions["elbow"][:, 2])
    horizontal_kf = axes[1, 1]
    kf_line = horizontal_kf.get_lines()[1]
    np.testing.assert_array_equal(kf_line.get_ydata(), poses["zhou-hu-kf"].joint_positions["elbow"][:, 1])
    assert [ax.get_title() for ax in axes[0]] == ["strapdown", "zhou-hu-kf"]
    # one row shares its scales, so estimators can be compared panel to panel
    assert axes[2, 0].get_xlim() == axes[2, 1].get_xlim() and axes[2, 0].get_ylim() == axes[2, 1].get_ylim()
    legend = [t.get_text() for t in fd.figure.legends[0].get_texts()]
    assert legend == ["truth", "shoulder", "strapdown", "zhou-hu-kf"]
    assert "n = 1" in fd.figure.get_suptitle()
    # a window draws only its samples
    w = figures.joint_trajectories(rec.time, rec.truth, poses, window=(2.0, 4.0))
    drawn = w.figure.axes[0].get_lines()[0].get_xdata()
    inside = (rec.time >= 2.0) & (rec.time <= 4.0)
    np.testing.assert_array_equal(drawn, rec.truth.joint_positions["elbow"][inside, 0])
    np.testing.assert_array_equal(w["window"], [2.0, 4.0])
    # the elevation swings the elbow forward: its true path reaches x = L sin 70°
    assert fd["truth/elbow"][:, 0].max() == pytest.approx(0.30 * np.sin(np.radians(70)), abs=2e-3)
    _assert_png(fd.save(tmp_path / "fig5.png"))


def test_joint_trajectories_accept_plain_mappings_and_name_missing_joints(run):
    rec, poses = run
    truth = {"wrist": np.asarray(rec.truth.joint_positions["wrist"])}
    est = {"kf": {"wrist": poses["zhou-hu-kf"].joint_positions["wrist"]}}
    fd = figures.joint_trajectories(rec.time, truth, est)
    assert len(fd.figure.axes) == 2  # one joint, two views, one estimator
    with pytest.raises(InputDataError, match="no joint 'elbow'"):
        figures.joint_trajectories(rec.time, truth, est, joints=["elbow"])


# -- Figs. 6/9-13: error bars -----------------------------------------------------------


def _rows():
    rng = np.random.default_rng(42)
    rows = []
    for est, scale in (("zhou-hu-kf", 0.02), ("strapdown", 0.08)):
        for rep in range(4):
            for target in ("elbow", "wrist"):
                for metric, unit in (("rms_position_x", "m"), ("rms_position_z", "m"),
                                     ("drift_position", "m/s")):
                    rows.append({"source": "elevation", "estimator": est,
                                 "trial": f"elevation/rep{rep:02d}", "repetition": rep,
                                 "target": target, "metric": metric,
                                 "value": float(scale * rng.uniform(0.5, 1.5)), "unit": unit})
    # another condition that must be filtered out by `where`
    rows.append({"source": "other", "estimator": "strapdown", "trial": "x", "repetition": 0,
                 "target": "elbow", "metric": "rms_position_x", "value": 99.0, "unit": "m"})
    return rows


def test_error_bars_are_means_and_sds_of_the_rows(tmp_path):
    rows = _rows()
    groups = {"RMS position error": ["rms_position_x", "rms_position_z"],
              "position drift": ["drift_position"]}
    fd = figures.error_bars(rows, groups, where={"source": "elevation"})
    assert list(fd["groups"]) == ["zhou-hu-kf", "strapdown"]
    p = "RMS position error"
    assert list(fd[f"{p}/targets"]) == ["elbow", "elbow", "wrist", "wrist"]
    assert list(fd[f"{p}/metrics"]) == ["rms_position_x", "rms_position_z"] * 2
    assert str(fd[f"{p}/unit"]) == "m" and str(fd["position drift/unit"]) == "m/s"
    for c, (t, m) in enumerate(zip(fd[f"{p}/targets"], fd[f"{p}/metrics"])):
        for g, est in enumerate(fd["groups"]):
            v = [r["value"] for r in rows if r["source"] == "elevation"
                 and r["estimator"] == est and r["target"] == t and r["metric"] == m]
            assert len(v) == 4 == fd[f"{p}/n"][c, g]
            assert fd[f"{p}/mean"][c, g] == pytest.approx(np.mean(v), rel=1e-12)
            assert fd[f"{p}/sd"][c, g] == pytest.approx(np.std(v, ddof=1), rel=1e-12)
            ci = bootstrap_mean_ci(v)  # the interval of the summary_<source>_ci tables
            assert (fd[f"{p}/ci_low"][c, g], fd[f"{p}/ci_high"][c, g]) == (ci.low, ci.high)
            assert 0.0 < ci.low < np.mean(v) < ci.high
    # the bars drawn have those heights, and the error bars run from CI low to CI high
    ax = fd.figure.axes[0]
    heights = np.array([b.get_height() for b in ax.patches]).reshape(2, 4)
    np.testing.assert_allclose(heights, fd[f"{p}/mean"].T)
    bars = [c for c in ax.containers if isinstance(c, BarContainer)]
    assert len(bars) == 2
    segments = bars[0].errorbar.lines[2][0].get_segments()
    np.testing.assert_allclose([s[0, 1] for s in segments], fd[f"{p}/ci_low"][:, 0])
    np.testing.assert_allclose([s[1, 1] for s in segments], fd[f"{p}/ci_high"][:, 0])
    assert ax.get_ylabel() == "RMS error (m)"
    assert fd.figure.axes[1].get_ylabel() == "position drift (m/s)"
    assert [t.get_text() for t in fd.figure.legends[0].get_texts()] == ["zhou-hu-kf", "strapdown"]
    assert "mean of n = 4; error bars: 95 % bootstrap CI" in fd.figure.get_suptitle()
    # printed at a journal column's width
    assert fd.figure.get_size_inches()[0] == pytest.approx(3.5)
    _assert_png(fd.save(tmp_path / "fig6.png"))


def test_error_bars_never_cross_below_zero_for_positive_errors():
    # a skewed positive error: one trial far off; mean - SD < 0, the CI of the mean stays > 0
    rows = [{"estimator": "e", "target": "wrist", "metric": "rms_position", "value": v, "unit": "m"}
            for v in (0.01, 0.01, 0.012, 0.011, 0.2)]
    fd = figures.error_bars(rows, {"RMS position error (3D)": ["rms_position"]})
    p = "RMS position error (3D)"
    assert fd[f"{p}/mean"][0, 0] - fd[f"{p}/sd"][0, 0] < 0
    assert fd[f"{p}/ci_low"][0, 0] > 0


def test_error_bars_refuse_mixed_units_and_empty_selections():
    rows = _rows()
    with pytest.raises(InputDataError, match="mixes units"):
        figures.error_bars(rows, {"mixed": ["rms_position_x", "drift_position"]})
    with pytest.raises(InputDataError, match="no rows"):
        figures.error_bars(rows, {"p": ["rms_position_x"]}, where={"source": "nowhere"})
    with pytest.raises(InputDataError, match="no rows for metrics rms_angle_x"):
        figures.error_bars(rows, {"angles": ["rms_angle_x"]})


def test_error_bars_from_a_scenario_result(tmp_path):
    doc = {
        "scenario": {"name": "fig", "repetitions": 3, "seed": 5},
        "sources": [{"name": "synthetic-arm", "label": "elevation",
                     "params": {**MOTION, "duration": 4.0}}],
        "estimators": [{"name": "strapdown", "label": "strapdown"},
                       {"name": "zhou-hu-kf", "label": "kf"}],
        "body_model": {"name": "upper-limb"},
    }
    sc = parse_scenario(doc)
    plan = plan_scenario(sc)
    result = ScenarioResult(sc, plan, list(run_scenario(sc, plan=plan)))
    fd = figures.error_bars(result, {"inclination": ["rms_inclination"]},
                            targets=["upper_arm", "forearm"])
    assert list(fd["groups"]) == ["strapdown", "kf"]
    assert list(fd["inclination/targets"]) == ["upper_arm", "forearm"]
    rows = result.rows()
    v = [r["value"] for r in rows if r["estimator"] == "kf" and r["target"] == "forearm"
         and r["metric"] == "rms_inclination"]
    assert len(v) == 3
    assert fd["inclination/mean"][1, 1] == pytest.approx(np.mean(v))
    assert fd["inclination/sd"][1, 1] == pytest.approx(np.std(v, ddof=1))
    assert str(fd["inclination/unit"]) == "deg"
    _assert_png(fd.save(tmp_path / "incl.png"))


# -- Fig. 4: histograms -----------------------------------------------------------------


def test_error_histograms_count_every_sample(run, tmp_path):
    rec, poses = run
    pose = poses["zhou-hu-kf"]
    errors = {j: metrics.position_error_norm(pose.joint_positions[j], rec.truth.joint_positions[j])
              for j in ("elbow", "wrist")}
    fd = figures.error_histograms(errors, bins=25, motion="elevation")
    edges = fd["edges"]
    assert edges.shape == (26,)
    pooled = np.concatenate(list(errors.values()))
    assert edges[0] == pooled.min() and edges[-1] == pooled.max()
    for j, e in errors.items():
        counts = fd[f"{j}/counts"]
        assert counts.sum() == rec.n_samples
        np.testing.assert_array_equal(counts, np.histogram(e, bins=edges)[0])
        assert float(fd[f"{j}/mean"]) == pytest.approx(np.mean(e))
        assert float(fd[f"{j}/sd"]) == pytest.approx(np.std(e, ddof=1))
    ax = fd.figure.axes[0]
    assert ax.get_xlabel() == "position error (m)" and ax.get_ylabel() == "samples per bin"
    drawn = ax.patches[0]  # the filled stairs of the first label
    assert drawn.get_label() == "elbow"
    _assert_png(fd.save(tmp_path / "fig4.png"))


def test_error_histograms_in_percent_drop_non_finite_values():
    dd = np.array([1.0, 2.0, np.nan, 2.5, np.inf, 4.0])
    fd = figures.error_histograms({"wrist ΔD/D": dd}, bins=[0.0, 2.0, 5.0], quantity="ΔD/D",
                                  unit="%")
    np.testing.assert_array_equal(fd["wrist ΔD/D/counts"], [1, 3])
    assert int(fd["wrist ΔD/D/dropped"]) == 2
    assert fd.figure.axes[0].get_xlabel() == "ΔD/D (%)"
    with pytest.raises(ParameterError, match="bins"):
        figures.error_histograms({"a": dd}, bins=0)
    with pytest.raises(InputDataError, match=r"shape \(N,\)"):
        figures.error_histograms({"a": np.zeros((3, 3))})


def test_error_bars_of_identical_values_draw():
    # the mean of equal values can differ from them by round-off, the collapsed CI cannot
    v = 1.9069223729838625e-16
    rows = [{"estimator": "noise", "target": "elbow", "metric": "rms_position", "value": v, "unit": "m"}] * 20
    assert np.mean([v] * 20) != v
    fd = figures.error_bars(rows, {"RMS position error (3D)": ["rms_position"]})
    assert fd["RMS position error (3D)/ci_low"][0, 0] == v
    fd = figures.metric_against_parameter([{**r, "source": "a"} for r in rows], "rms_position", {"a": 1.0})
    assert fd["elbow/ci_high"][0, 0] == v


def test_estimators_beyond_ten_get_colours_and_line_styles_of_their_own():
    from fusionlab.figures import color_for, line_style_for

    styles = {(color_for(i), line_style_for(i)) for i in range(20)}
    assert len({color_for(i) for i in range(20)}) == 20 and len(styles) == 20
    assert [line_style_for(i) for i in (0, 9, 10, 19, 20)] == ["-", "-", "--", "--", ":"]


def test_legend_columns_fit_the_width_and_fill_the_rows_evenly():
    from fusionlab.figures import legend_columns

    names = [f"estimator {i:02d}" for i in range(7)]  # 12 characters
    # a column of 12 characters at 10 pt: (0.55 * 12 + 4.5) * 10 / 72 = 1.54 in
    assert legend_columns(names, 9.3, 10.0) == 4       # 6 fit, so 2 rows: 4 + 3
    assert legend_columns(names, 1.0, 10.0) == 1
    assert legend_columns(names[:3], 9.3, 10.0) == 3
    assert legend_columns(names, 20.0, 10.0, most=3) == 3


def test_error_bar_labels_wrap_a_long_target_name_only_where_it_does_not_fit():
    metrics = ["rms_angle_x", "rms_angle_y", "rms_angle_z"]
    rows = [{"estimator": "e", "target": t, "metric": m, "value": 1.0, "unit": "deg"}
            for t in ("upper_arm", "forearm") for m in metrics]
    six = figures.error_bars(rows, {"angles": metrics})      # 6 categories in 3.5 in: 0.35 in each
    [ax] = six.figure.axes
    assert [t.get_text() for t in ax.get_xticklabels()][:4] == ["upper\narm\nangle x", "upper\narm\nangle y",
                                                                "upper\narm\nangle z", "forearm\nangle x"]
    two = figures.error_bars(rows, {"angles": ["rms_angle_x"]})
    [ax] = two.figure.axes
    assert [t.get_text() for t in ax.get_xticklabels()] == ["upper arm\nangle x", "forearm\nangle x"]


def test_wrap_label_breaks_a_chain_after_its_plus_signs():
    from fusionlab.figures import wrap_label

    # 20 characters a line in 1.1 in at 7 pt (0.55 * 7 / 72 in per character), 9 in 0.5 in
    assert wrap_label("zhou-hu-kf + ball-joint-acc + 2dof-heading", 1.1, 7.0) == \
        "zhou-hu-kf +\nball-joint-acc +\n2dof-heading"
    assert wrap_label("zhou-hu-kf", 1.1, 7.0) == "zhou-hu-kf"
    assert wrap_label("elbow in trunk", 1.1, 7.0) == "elbow in trunk"
    assert wrap_label("elbow in trunk", 0.5, 7.0) == "elbow in\ntrunk"
    assert wrap_label("elbow in trunk", 0.3, 7.0) == "elbow\nin\ntrunk"

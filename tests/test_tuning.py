"""Parameter tuning (TAGP) with held-out evaluation: fusionlab.analysis.tuning."""

from __future__ import annotations

import pickle
from typing import ClassVar

import numpy as np
import pytest

from fusionlab import runner
from fusionlab.analysis.tuning import (
    POOLED,
    Objective,
    PooledTrials,
    RecordingTrials,
    SearchSpace,
    SourceTrials,
    TrialAccessError,
    TrialView,
    TuningError,
    TuningSpec,
    Validation,
    make_folds,
    parse_tuning,
    scenario_trial_sets,
    select_tagp,
    tune,
)
from fusionlab.errors import ParameterError, ScenarioError
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.hookspecs import hookimpl
from fusionlab.registry import build_registry, get_registry
from fusionlab.scenario.model import ComponentSpec
from fusionlab.sources.synthetic.source import SyntheticArmSource

from .fakes import Frozen, StillSource

SHORT = {"duration": 6.0, "rate": 25.0}
KF_GRID = [0.005, 0.01, 0.02, 0.04]  # 0.04 is ZhouHuKF's default acc_noise


@pytest.fixture(scope="module")
def recordings():
    """Six short two-sensor trials: three motions, two noise seeds each."""
    recs = []
    for motion in ("sinusoid", "elevation", "flexion_extension"):
        recs += list(SyntheticArmSource(motion=motion, **SHORT).recordings([11, 12]))
    return recs


def independent_value(rec, name, params):
    """Mean rms_inclination over the sensors of one run, computed without
    fusionlab.analysis.tuning."""
    cls = get_registry().load("estimator", name)
    q = runner.estimate_sensors(cls(**params), rec, "static")
    metrics = runner.evaluate_run(rec, q, None)
    return float(np.mean([m.value for m in metrics if m.metric == "rms_inclination"]))


@pytest.fixture(scope="module")
def brute(recordings):
    """value[(acc_noise, trial)] for every grid value and trial, by direct runs."""
    return {
        (a, r.name): independent_value(r, "zhou-hu-kf", {"acc_noise": a})
        for a in KF_GRID
        for r in recordings
    }


def kf_spec(validation=None):
    space = SearchSpace.grid("kf", "zhou-hu-kf", {"acc_noise": KF_GRID})
    return TuningSpec((space,), Objective(), validation or Validation())


@pytest.fixture(scope="module")
def loo(recordings):
    progress = []
    result = tune(
        kf_spec(),
        RecordingTrials(recordings),
        workers=1,
        on_progress=lambda d, n: progress.append((d, n)),
    )
    return result, progress


# -- folds --------------------------------------------------------------------------------


def test_leave_one_out_has_one_fold_per_trial_each_holding_out_that_trial():
    names = [f"t{i}" for i in range(7)]
    folds = make_folds(names)
    assert len(folds) == 7
    for i, f in enumerate(folds):
        assert f.held_out == (names[i],)
        assert f.train == tuple(n for n in names if n != names[i])


def test_k_fold_assignment_is_a_seeded_deterministic_partition():
    names = [f"t{i}" for i in range(8)]
    v = Validation("k-fold", 3, seed=5)
    a, b = make_folds(names, v), make_folds(names, v)
    assert a == b
    held = [n for f in a for n in f.held_out]
    assert sorted(held) == sorted(names)  # every trial held out exactly once
    assert sorted(len(f.held_out) for f in a) == [2, 3, 3]
    perm = np.random.default_rng(5).permutation(8)  # the documented rule
    for f in a:
        assert set(f.held_out) == {names[int(i)] for i in perm[f.index :: 3]}
        assert set(f.train) == set(names) - set(f.held_out)


@pytest.mark.parametrize("k", [1, 9, True])
def test_k_outside_2_to_n_is_rejected(k):
    with pytest.raises(ParameterError, match="folds"):
        make_folds([f"t{i}" for i in range(8)], Validation("k-fold", k))


# -- TAGP and the guard ---------------------------------------------------------------------


def test_select_tagp_takes_the_lowest_mean_and_breaks_ties_by_order_and_ranks_nan_last():
    values = {
        (0, "a"): 2.0,
        (0, "b"): 2.0,
        (1, "a"): 1.0,
        (1, "b"): 3.0,
        (2, "a"): np.nan,
        (2, "b"): 0.0,
        (3, "a"): 1.5,
        (3, "b"): 2.5,
    }
    view = TrialView(values, ["a", "b"], 4, "tuning")
    assert select_tagp(view) == (0, 2.0)  # 0, 1 and 3 all average 2.0; NaN-mean 2 is out
    assert select_tagp(TrialView(values, ["b"], 4, "tuning")) == (2, 0.0)
    with pytest.raises(TuningError, match="no candidate"):
        select_tagp(TrialView({(0, "a"): np.nan}, ["a"], 1, "tuning"))


def test_a_view_refuses_trials_outside_its_phase_and_records_what_it_served():
    values = {(0, "a"): 1.0, (0, "b"): 2.0}
    view = TrialView(values, ["a"], 1, "tuning")
    assert view.value(0, "a") == 1.0
    with pytest.raises(TrialAccessError, match="tuning phase may not use trial 'b'"):
        view.value(0, "b")
    assert view.touched == {"a"}


# -- tuning on synthetic trials ---------------------------------------------------------------


def test_in_sample_is_the_grid_minimum_and_never_above_the_default_in_the_grid(
    loo, brute, recordings
):
    result, _ = loo
    kf = result.estimator("kf")
    names = [r.name for r in recordings]
    means = [float(np.mean([brute[(a, t)] for t in names])) for a in KF_GRID]
    assert kf.candidate_errors == tuple(means)
    assert kf.in_sample_error == min(means)
    assert kf.in_sample_params == {"acc_noise": KF_GRID[int(np.argmin(means))]}
    assert kf.default_error == means[KF_GRID.index(ZhouHuKF().acc_noise)]  # {} and the default are one cell
    assert kf.in_sample_error <= kf.default_error


def test_held_out_uses_only_trials_the_tuning_never_saw(loo, brute, recordings):
    result, _ = loo
    kf = result.estimator("kf")
    by_name = {r.name: r for r in recordings}
    assert len(kf.folds) == len(recordings)
    for fr in kf.folds:
        fold = fr.fold
        assert fr.tuning_trials_used == set(fold.train)
        assert fr.held_out_trials_used == set(fold.held_out)
        assert fr.tuning_trials_used.isdisjoint(fr.held_out_trials_used)
        # the choice is the TAGP of the training trials alone (brute force, no tuning code)
        train_means = [float(np.mean([brute[(a, t)] for t in fold.train])) for a in KF_GRID]
        assert fr.params == {"acc_noise": KF_GRID[int(np.argmin(train_means))]}
        assert fr.train_error == min(train_means)
        # the held-out value equals a fresh run of the chosen params on the held-out trials only
        fresh = [
            independent_value(by_name[t], "zhou-hu-kf", dict(fr.params)) for t in fold.held_out
        ]
        assert fr.held_out_error == float(np.mean(fresh))
    assert kf.held_out_error == float(np.mean([f.held_out_error for f in kf.folds]))
    held_rows = [r for r in kf.rows if r.kind == "held-out"]
    assert sorted(r.trial for r in held_rows) == sorted(by_name)
    for r in held_rows:
        assert r.value == brute[(r.params["acc_noise"], r.trial)]


def test_k_fold_tuning_matches_brute_force(recordings, brute):
    v = Validation("k-fold", 3, seed=2)
    result = tune(kf_spec(v), RecordingTrials(recordings), workers=1)
    kf = result.estimator("kf")
    assert [f.fold for f in kf.folds] == list(make_folds([r.name for r in recordings], v))
    for fr in kf.folds:
        assert fr.tuning_trials_used == set(fr.fold.train)
        assert fr.held_out_trials_used == set(fr.fold.held_out)
        assert fr.tuning_trials_used.isdisjoint(fr.held_out_trials_used)
        train_means = [float(np.mean([brute[(a, t)] for t in fr.fold.train])) for a in KF_GRID]
        choice = KF_GRID[int(np.argmin(train_means))]
        assert fr.params == {"acc_noise": choice}
        assert fr.held_out_error == float(np.mean([brute[(choice, t)] for t in fr.fold.held_out]))


def test_each_cell_is_computed_once_and_progress_counts_them(loo, recordings):
    result, progress = loo
    assert result.cells == len(KF_GRID) * len(recordings)  # the default shares the 0.02 cells
    assert progress[0] == (0, result.cells) and progress[-1] == (result.cells, result.cells)
    assert [d for d, _ in progress] == sorted(d for d, _ in progress)


@pytest.mark.timing
def test_one_worker_and_two_workers_give_bit_identical_results():
    trials = SourceTrials(
        SyntheticArmSource, {"motion": "elevation", **SHORT}, seeds=[1, 2, 3, 4], label="elev"
    )
    spec = TuningSpec(
        (SearchSpace.grid("mad", "ahrs-madgwick", {"gain": [0.01, 0.1]}),),
        validation=Validation("k-fold", 2, seed=0),
    )
    one = tune(spec, trials, workers=1)
    two = tune(spec, trials, workers=2)
    a, b = one.estimator("mad"), two.estimator("mad")
    assert np.array_equal(np.array(a.values), np.array(b.values))  # exact
    assert a == b and one == two


def test_recording_trials_pickle_to_equal_arrays(recordings):
    back = pickle.loads(pickle.dumps(RecordingTrials(recordings[:2])))
    for rec in recordings[:2]:
        got = back.load(rec.name)
        assert got.static_samples == rec.static_samples and got.rate == rec.rate
        for s in rec.sensors:
            assert np.array_equal(got.sensors[s].gyr, rec.sensors[s].gyr)
            assert got.sensors[s].placement == rec.sensors[s].placement
            assert np.array_equal(
                got.truth.sensor_orientations[s], rec.truth.sensor_orientations[s]
            )


# -- failures, counting (fake estimator) -----------------------------------------------------------


class Fragile(Frozen):
    """Frozen, but fails above gain 0.8 and counts its constructions."""

    built: ClassVar[list[float]] = []

    def __init__(self, gain: float = 0.5):
        super().__init__(gain=gain)
        Fragile.built.append(gain)

    def _update(self, gyr, acc, mag, first):
        if self.gain > 0.8:
            raise RuntimeError("diverged")
        return self.q_


class _Plugin:
    @staticmethod
    @hookimpl
    def fusionlab_register_estimators(register):
        register("fragile", Fragile)


def test_failed_runs_rank_last_ties_go_first_and_duplicates_are_not_recomputed():
    reg = build_registry(autoload=False, extra_plugins=[("test", _Plugin)])
    trials = RecordingTrials(StillSource(samples=30).recordings([1, 2, 3]))
    spec = TuningSpec(
        (
            SearchSpace("a", "fragile", {}, ({"gain": 0.9}, {"gain": 0.3}, {"gain": 0.5})),
            SearchSpace("b", "fragile", {"gain": 0.3}, ({}, {"gain": 0.6})),
        )
    )
    Fragile.built.clear()
    result = tune(spec, trials, registry=reg, workers=1)
    # unique (params, trial) cells: gains 0.9, 0.3, 0.5 (= a's default), 0.6 on 3 trials
    assert result.cells == 12 and len(Fragile.built) == 12
    a = result.estimator("a")
    assert all(np.isnan(a.values[0])) and {f[0] for f in a.failures} == {0}
    assert "diverged" in a.failures[0][2]
    assert a.in_sample_choice == 1  # Frozen ignores the gain: 0.3 and 0.5 tie, first wins
    assert a.values[1] == a.values[2]
    assert all(f.choice == 1 for f in a.folds)

    broken = TuningSpec((SearchSpace("a", "fragile", {}, ({"gain": 0.9},)),))
    with pytest.raises(TuningError, match=r"'a'.*no candidate.*diverged"):
        tune(broken, trials, registry=reg, workers=1)


# -- pooled trial sets ------------------------------------------------------------------------


def test_pooled_trials_join_the_sources_and_pickle():
    still = SourceTrials(StillSource, {"samples": 20}, seeds=(1, 2), label="still")
    arm = SourceTrials(SyntheticArmSource, {"motion": "elevation", **SHORT}, seeds=(3,),
                       label="arm")
    pooled = pickle.loads(pickle.dumps(PooledTrials([still, arm])))
    assert pooled.names == ("still#0", "still#1", "arm#0")
    assert pooled.load("arm#0").rate == 25.0
    assert np.array_equal(pooled.load("still#1").sensors["imu"].gyr,
                          still.load("still#1").sensors["imu"].gyr)
    with pytest.raises(Exception, match="no trial named"):
        pooled.load("arm#1")
    with pytest.raises(Exception, match="repeated: 'still#0'"):
        PooledTrials([still, still])


def test_pool_tunes_once_on_every_source_and_folds_cross_the_sources():
    from fusionlab.scenario import parse_scenario

    reg = build_registry(autoload=False, extra_plugins=[("test", _Plugin)])
    table = {
        "scenario": {"repetitions": 2},
        "sources": [{"name": "synthetic-arm", "label": "sim", "params": {"motion": "elevation", **SHORT}},
                    {"name": "synthetic-arm", "label": "sim100",
                     "params": {"motion": "sinusoid", "duration": 6.0, "rate": 100.0}}],
        "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
        "tuning": {"pool": True, "estimators": {"kf": {"grid": {"acc_noise": [0.02, 0.04]}}}},
    }
    sc = parse_scenario(table, registry=reg)
    assert sc.tuning.pool is True
    seeds = (5, 6)
    sets = scenario_trial_sets(sc, seeds, reg)
    assert list(sets) == [POOLED]
    assert sets[POOLED].names == ("sim#0", "sim#1", "sim100#0", "sim100#1")
    result = tune(sc.tuning, sets[POOLED], registry=reg, workers=1)
    kf = result.estimator("kf")
    assert len(kf.folds) == 4 and result.trials == sets[POOLED].names
    # the pooled in-sample error is the plain mean over the four trials
    assert kf.in_sample_error == pytest.approx(np.mean(kf.values[kf.in_sample_choice]))
    table["tuning"]["pool"] = False
    per_source = scenario_trial_sets(parse_scenario(table, registry=reg), seeds, reg)
    assert list(per_source) == ["sim", "sim100"]
    table["tuning"]["pool"] = "yes"
    with pytest.raises(ScenarioError, match="tuning.pool"):
        parse_scenario(table, registry=reg)


# -- parsing ----------------------------------------------------------------------------------

ESTIMATORS = (
    ComponentSpec("estimator", "zhou-hu-kf", "kf", {"iterate": False}, "estimators[0]"),
    ComponentSpec("estimator", "ahrs-madgwick", "madgwick", {}, "estimators[1]"),
)


def parse(table, **kw):
    return parse_tuning(table, estimators=ESTIMATORS, file="s.toml", **kw)


def test_parse_builds_typed_spaces_keeping_the_scenario_parameters():
    spec = parse(
        {
            "validation": "k-fold",
            "folds": 3,
            "seed": 7,
            "workers": 2,
            "estimators": {
                "kf": {"grid": {"acc_noise": [1, 0.05], "max_iterations": [2, 3]}},
                "madgwick": {"list": [{}, {"gain": 0.1}]},
            },
        }
    )
    assert spec.objective == Objective("rms_inclination", ())
    assert spec.validation == Validation("k-fold", 3, 7) and spec.workers == 2
    kf, mad = spec.spaces
    assert kf.base_params == {"iterate": False}
    assert kf.candidates == (
        {"acc_noise": 1.0, "max_iterations": 2},
        {"acc_noise": 1.0, "max_iterations": 3},
        {"acc_noise": 0.05, "max_iterations": 2},
        {"acc_noise": 0.05, "max_iterations": 3},
    )
    assert isinstance(kf.candidates[0]["acc_noise"], float)
    assert kf.param_sets[0] == {"iterate": False, "acc_noise": 1.0, "max_iterations": 2}
    assert mad.candidates == ({}, {"gain": 0.1})


@pytest.mark.parametrize(
    "table, where, text",
    [
        (
            {"estimators": {"kf": {"grid": {"acc_nose": [0.1]}}}},
            "s.toml: tuning.estimators.kf.grid.acc_nose",
            "did you mean 'acc_noise'",
        ),
        (
            {"estimators": {"kf": {"grid": {"acc_noise": [0.1, "x"]}}}},
            "s.toml: tuning.estimators.kf.grid.acc_noise[1]",
            "expected a number",
        ),
        (
            {"estimators": {"kf": {"grid": {"acc_noise": [0.1, -1.0]}}}},
            "s.toml: tuning.estimators.kf.grid.acc_noise[1]",
            "acc_noise",
        ),
        (
            {"estimators": {"kf": {"grid": {"acc_noise": []}}}},
            "s.toml: tuning.estimators.kf.grid.acc_noise",
            "non-empty",
        ),
        (
            {"estimators": {"madgwick": {"list": [{"gain": 0.1}, {"gian": 0.2}]}}},
            "s.toml: tuning.estimators.madgwick.list[1].gian",
            "did you mean 'gain'",
        ),
        (
            {"estimators": {"madgwik": {"grid": {"gain": [0.1]}}}},
            "s.toml: tuning.estimators.madgwik",
            "did you mean 'madgwick'",
        ),
        (
            {"estimators": {"kf": {"gird": {"acc_noise": [0.1]}}}},
            "s.toml: tuning.estimators.kf.gird",
            "did you mean 'grid'",
        ),
        (
            {"metric": "rms_inclinaton", "estimators": {"kf": {"list": [{}]}}},
            "s.toml: tuning.metric",
            "did you mean 'rms_inclination'",
        ),
        (
            {"metric": "rms_position", "estimators": {"kf": {"list": [{}]}}},
            "s.toml: tuning.metric",
            "without a body model",
        ),
        (
            {"validation": "leave-one-out", "folds": 3, "estimators": {"kf": {"list": [{}]}}},
            "s.toml: tuning.folds",
            "k-fold",
        ),
        (
            {"validation": "kfold", "estimators": {"kf": {"list": [{}]}}},
            "s.toml: tuning.validation",
            "did you mean 'k-fold'",
        ),
        (
            {"fold": 3, "estimators": {"kf": {"list": [{}]}}},
            "s.toml: tuning.fold",
            "did you mean 'folds'",
        ),
    ],
)
def test_parse_errors_name_the_key_path_and_the_closest_name(table, where, text):
    with pytest.raises(ScenarioError) as info:
        parse(table)
    assert info.value.where == where
    assert text in str(info.value)


def test_parse_checks_targets_against_the_body_model_segments():
    spec = parse(
        {"targets": ["forearm"], "estimators": {"kf": {"list": [{}]}}}, has_body_model=True
    )
    assert spec.objective.targets == ("forearm",)
    with pytest.raises(ScenarioError, match="did you mean 'forearm'") as info:
        parse({"targets": ["forarm"], "estimators": {"kf": {"list": [{}]}}}, has_body_model=True)
    assert info.value.where == "s.toml: tuning.targets[0]"


def test_objective_averages_the_chosen_targets_and_names_missing_ones():
    from fusionlab.analysis.metrics import MetricValue

    ms = [
        MetricValue("upper_arm", "rms_inclination", 1.0, "deg"),
        MetricValue("forearm", "rms_inclination", 4.0, "deg"),
        MetricValue("forearm", "rms_heading", 100.0, "deg"),
    ]
    assert Objective().value(ms) == 2.5
    assert Objective("rms_inclination", ("forearm",)).value(ms) == 4.0
    with pytest.raises(TuningError, match="'wrist'.*reported: 'upper_arm', 'forearm'"):
        Objective("rms_inclination", ("wrist",)).value(ms)

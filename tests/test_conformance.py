"""Every registered estimator and the built-in sources pass the conformance kit.

Estimators are discovered through the registry, so whatever plugins are installed
are checked too; an estimator with a ``use_magnetometer`` parameter is checked in
6D and 9D (label ``<name>-9d``). A check a built-in genuinely fails is declared
below with its measured reason (a strict xfail: it must keep failing).
"""

from __future__ import annotations

import functools
from typing import ClassVar

import numpy as np
import pytest

from fusionlab import quaternion as quat
from fusionlab.analysis.metrics import inclination_error
from fusionlab.estimators.ahrs_filters import AhrsMahony
from fusionlab.estimators.strapdown import Strapdown
from fusionlab.recording_io import save_recording
from fusionlab.registry import build_registry
from fusionlab.sources.replay import ReplaySource
from fusionlab.sources.synthetic.source import SyntheticArmSource
from fusionlab.testing import (
    KNOWN_TAGS,
    SOURCE_CHECKS,
    check_north_on_y,
    get_tags,
    parametrize_with_checks,
)
from fusionlab.testing import signals as sig

REGISTRY = build_registry()


#: Registered estimators left out of the kit, with the reason: pseudo-estimators that
#: read the recording's ground truth (class attribute ``needs_truth``) have no
#: sample-based path for the kit's signals to exercise.
EXCLUDED: dict[str, str] = {}


def _factories() -> dict[str, object]:
    out: dict[str, object] = {}
    for component in REGISTRY.components("estimator"):
        cls = component.load()  # a plugin whose class cannot be imported fails collection loudly
        if getattr(cls, "needs_truth", False):
            EXCLUDED[component.name] = ("needs ground truth: perturbs the recording's true orientations "
                                        "and raises on IMU samples alone")
            continue
        out[component.name] = cls
        if "use_magnetometer" in cls.param_names():
            out[f"{component.name}-9d"] = functools.partial(cls, use_magnetometer=True)
    return out


FACTORIES = _factories()

EXPECTED_FAILURES = {
    "ahrs-complementary": {
        "check_rotation_sign": (
            "6D ahrs Complementary blends roll and pitch only; the adapter holds yaw at its "
            "initial value, so +90° about z in 2 s ends 90.0° from the truth (x and y: 0.0°)"
        ),
    },
}
EXPECTED_FAILURES = {k: v for k, v in EXPECTED_FAILURES.items() if k in FACTORIES}


def test_builtins_are_all_checked():
    for name in ("zhou-hu-kf", "strapdown", "ahrs-madgwick", "ahrs-mahony", "ahrs-ekf",
                 "ahrs-complementary"):
        assert name in FACTORIES
    for name in ("ahrs-madgwick", "ahrs-mahony", "ahrs-ekf", "ahrs-complementary"):
        assert get_tags(FACTORIES[f"{name}-9d"]()).uses_magnetometer


def test_truth_based_pseudo_estimators_are_excluded_and_refuse_samples():
    from fusionlab.errors import InputDataError

    assert "angle-noise" in EXCLUDED and "angle-noise" not in FACTORIES
    assert all(getattr(REGISTRY.load("estimator", name), "needs_truth", False) for name in EXCLUDED)
    assert not any(getattr(cls, "needs_truth", False) for cls in FACTORIES.values()
                   if isinstance(cls, type))
    s = sig.level_at_rest(duration=1.0, rate=25.0)
    est = REGISTRY.load("estimator", "angle-noise")(variance_deg2=2.0)
    with pytest.raises(InputDataError, match="needs the recording's ground truth"):
        est.estimate(s.gyr, s.acc, rate=s.rate)
    with pytest.raises(InputDataError, match="ground truth"):
        est.reset(s.rate)


def test_no_plugin_failed_to_load():
    assert REGISTRY.failed == []


@parametrize_with_checks(FACTORIES, expected_failures=EXPECTED_FAILURES)
def test_estimator_conformance(estimator_factory, check):
    check(estimator_factory)


# -- the kit's KNOWN_TAGS stay honest ---------------------------------------------------


def test_known_tags_name_real_classes():
    assert set(KNOWN_TAGS) == {
        "fusionlab.estimators.strapdown:Strapdown",
        "fusionlab.estimators.ahrs_filters:AhrsMahony",
    }


def test_strapdown_really_does_not_correct_its_inclination():
    s = sig.level_at_rest(duration=10.0, rate=25.0)
    q = Strapdown().estimate(s.gyr, s.acc, rate=s.rate, q0=sig.tilted(s.truth[0], 15.0))
    assert np.degrees(inclination_error(q[-1:], s.truth[-1:]))[0] == pytest.approx(15.0, abs=1e-9)


def test_mahony_9d_heading_really_needs_the_longer_settle_time():
    class DefaultSettle(AhrsMahony):
        conformance_tags: ClassVar[dict] = {"heading_settle_time": 60.0}

    with pytest.raises(AssertionError, match=r"yaw \+95\.2° after 60 s"):
        check_north_on_y(functools.partial(DefaultSettle, use_magnetometer=True))
    s = sig.level_at_rest(duration=120.0, rate=25.0, yaw_deg=90.0)
    q = AhrsMahony(use_magnetometer=True).estimate(s.gyr, s.acc, s.mag, rate=s.rate, q0=quat.IDENTITY)
    yaw = np.degrees(quat.to_euler_zyx(q)[:, 2])
    assert np.max(np.abs(yaw[70 * 25:] - 90.0)) < 2.5  # 2.26° measured


# -- sources ----------------------------------------------------------------------------

SEEDS = (3, 4)


def _synthetic() -> SyntheticArmSource:
    return SyntheticArmSource(motion="elevation", duration=3.0, static_duration=1.0, rate=25.0)


@pytest.fixture(scope="module")
def source_factories(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    for rec in _synthetic().recordings(SEEDS):
        save_recording(rec, folder / f"{rec.name.replace('/', '_')}.npz")
    return {
        "synthetic-arm": _synthetic,
        "replay": functools.partial(ReplaySource, path=str(folder)),
    }


@pytest.mark.parametrize("check", SOURCE_CHECKS, ids=[c.__name__ for c in SOURCE_CHECKS])
@pytest.mark.parametrize("source", ["synthetic-arm", "replay"])
def test_source_conformance(source_factories, source, check):
    assert REGISTRY.load("source", source) in (SyntheticArmSource, ReplaySource)
    check(source_factories[source], SEEDS)


def test_replay_gives_back_what_was_saved(source_factories):
    saved = list(_synthetic().recordings(SEEDS))
    replayed = list(source_factories["replay"]().recordings(SEEDS))
    assert [r.name for r in replayed] == [r.name for r in saved]
    for a, b in zip(saved, replayed):
        for sensor in a.sensors:
            assert np.array_equal(a.sensors[sensor].acc, b.sensors[sensor].acc)
            assert np.array_equal(a.sensors[sensor].time, b.sensors[sensor].time)

"""Accuracy figures of ``ball-joint-acc`` and of the joint-centre estimate on the simulated arm.

Run from the repository root (a few minutes on one core)::

    python benchmarks/ball_joint.py [--seeds 1 2 3 4 5]

The data: 60 s of ``joint_exercise`` at 25 Hz, trunk leaning 12° every 4 s (so the
shoulder centre accelerates horizontally), trunk, upper-arm and forearm sensors,
MTx-like errors, one recording per seed; each sensor's orientation from ``zhou-hu-kf``
(6D, static start). Printed per seed:

* the RMS relative heading across the shoulder (trunk sensor → upper-arm sensor) over
  the whole minute: the 6D filter alone, ``ball-joint-acc`` with the simulator's
  shoulder centres, and with the centres estimated from the first 20 s (then from
  20 s on);
* the joint centres estimated from the whole minute (Seel et al. 2014,
  ``estimate_joint_center``): the error of the shoulder centre (trunk, upper arm) and
  of the elbow centre (upper arm, forearm) in mm, and of the upper arm's length;
* the same trial with a still trunk: what ``ball-joint-acc`` reports;
* through ``compare`` (scenario seed 11, 5 repetitions of the same motion, the
  ``upper-limb`` model with the trunk, the declared shoulder and elbow): the RMS elbow and
  wrist positions in the trunk frame and the relative headings, for ``zhou-hu-kf``
  alone and followed by ``ball-joint-acc``.

Default parameters throughout; nothing here is tuned on these recordings.

``--tune`` prints instead the table the defaults of ``acc_noise``, ``still_threshold_deg_s``
and ``still_time`` were chosen from: the training motions ``reach``, ``hand_to_mouth``
and ``joint_exercise`` (never ``drink`` or ``elevation``, which
``scenarios/joint_constraints.toml`` reports), 62 s at 25 Hz, MTx-like errors, the trunk
leaning 10° every 6 s and 12° every 4 s, seeds 1 and 2 (``--seeds``), ``zhou-hu-kf`` then
``ball-joint-acc`` with the simulator's shoulder centres; the RMS relative heading across
the shoulder and of the whole relative orientation (trunk sensor → upper-arm sensor,
the total angle), over the whole run, deg, mean over motions and seeds, one parameter
changed at a time. Then the same motions through ``compare`` (3 repetitions, scenario
seed 99, ``zhou-hu-kf + ball-joint-acc + 2dof-heading``, the ``upper-limb`` model with
the trunk and the declared joints): the relative headings and the elbow and wrist in
the trunk's frame, for the defaults, the heading never held (``max_heading_std_deg``
179) and the relative heading alone handed on.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from fusionlab import quaternion as quat
from fusionlab.analysis import metrics
from fusionlab.constraints import SensorJoint
from fusionlab.constraints.ball_joint import BallJointAcc
from fusionlab.constraints.joint_center import estimate_joint_center, segment_length
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint
from fusionlab.registry import build_registry
from fusionlab.runner import compare, estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource


def _trial(seed: int, trunk_deg: float):
    source = SyntheticArmSource(motion="joint_exercise", duration=60.0, sensor_model="mtx", trunk_motion_deg=trunk_deg,
                                trunk_period=4.0, trunk_sensor=True)
    rec = next(iter(source.recordings([seed])))
    return rec, estimate_sensors(ZhouHuKF(), rec, "static")


def _joints(rec, declared: bool) -> tuple[SensorJoint, ...]:
    centers = rec.meta["joint_centers"]
    joints = (Joint("shoulder", "spherical", "trunk", "upper_arm", centers=centers["shoulder"] if declared else None),
              Joint("elbow", "2dof", "upper_arm", "forearm", axes=rec.meta["joint_axes"]["elbow"]["2dof"],
                    centers=centers["elbow"] if declared else None))
    return tuple(SensorJoint(j, j.parent, j.child) for j in joints)


def _rms_deg(rec, q, first: int = 0) -> float:
    truth = rec.truth.sensor_orientations
    e = metrics.relative_heading_error(q["trunk"][first:], truth["trunk"][first:], q["upper_arm"][first:],
                                       truth["upper_arm"][first:])
    return math.degrees(float(np.sqrt(np.mean(e ** 2))))


TRAINING = ("reach", "hand_to_mouth", "joint_exercise")
TRUNKS = ((10.0, 6.0), (12.0, 4.0))
#: One parameter changed at a time against the defaults (--tune).
VARIANTS = (
    ("defaults", {}),
    ("still update off", {"still_threshold_deg_s": 0.0}),
    ("still_threshold_deg_s 2", {"still_threshold_deg_s": 2.0}),
    ("still_threshold_deg_s 4", {"still_threshold_deg_s": 4.0}),
    ("still_time 0.25 s", {"still_time": 0.25}),
    ("still_time 1 s", {"still_time": 1.0}),
    ("acc_noise 0.07", {"acc_noise": 0.07}),
    ("acc_noise 0.15", {"acc_noise": 0.15}),
    ("initial_heading_std_deg 10", {"initial_heading_std_deg": 10.0}),
    ("relative heading only", {"relative_inclination": False}),
)


def _relative_rms_deg(rec, q) -> float:
    """RMS total angle of the error of the trunk → upper-arm relative orientation, deg."""
    truth = rec.truth.sensor_orientations
    est = quat.multiply(quat.conjugate(q["trunk"]), q["upper_arm"])
    ref = quat.multiply(quat.conjugate(truth["trunk"]), truth["upper_arm"])
    return math.degrees(float(np.sqrt(np.mean(metrics.total_angle_error(est, ref) ** 2))))


def _tune(seeds: list[int]) -> None:
    trials = []
    for trunk_deg, trunk_period in TRUNKS:
        for motion in TRAINING:
            for seed in seeds:
                source = SyntheticArmSource(motion=motion, duration=62.0, rate=25.0, sensor_model="mtx",
                                            trunk_motion_deg=trunk_deg, trunk_period=trunk_period, trunk_sensor=True)
                rec = next(iter(source.recordings([seed])))
                trials.append(((trunk_deg, trunk_period), rec, estimate_sensors(ZhouHuKF(), rec, "static")))
    heads = [f"{what} {d:g}°/{p:g} s" for what in ("heading", "orientation") for d, p in TRUNKS]
    print("across the shoulder, RMS deg, relative heading and relative orientation, trunk lean/period; mean "
          f"over {', '.join(TRAINING)} x seeds {', '.join(map(str, seeds))}")
    print(f"{'variant':30}" + "".join(f"{h:>22}" for h in heads))

    def row(name: str, outputs: list[tuple[tuple[float, float], object, dict | None]]) -> None:
        cells = []
        for metric in (_rms_deg, _relative_rms_deg):
            for t in TRUNKS:
                v = [metric(rec, q) if q is not None else math.nan for trunk, rec, q in outputs if trunk == t]
                cells.append(f"{np.mean(v):22.2f}")
        print(f"{name:30}" + "".join(cells), flush=True)

    row("zhou-hu-kf alone", [(trunk, rec, q) for trunk, rec, q in trials])
    for name, params in VARIANTS:
        outputs = []
        for trunk, rec, q in trials:
            result = BallJointAcc(**params).apply(rec.sensors, q, rate=rec.rate, joints=_joints(rec, True))
            outputs.append((trunk, rec, dict(result.orientations) if result.ok else None))
        row(name, outputs)


#: Variants of the --tune table through compare.
PIPELINE_VARIANTS = (
    ("defaults", {}),
    ("heading never held", {"max_heading_std_deg": 179.0}),
    ("relative heading only", {"relative_inclination": False}),
)


def _tune_pipeline() -> None:
    print("\nthrough compare, zhou-hu-kf + ball-joint-acc + 2dof-heading, mean of "
          f"{', '.join(TRAINING)} x 3 repetitions")
    print(f"{'trunk':>9} {'variant':24} {'shoulder':>9} {'elbow':>7} {'elbow in trunk':>15} {'wrist in trunk':>15}")
    for trunk_deg, trunk_period in TRUNKS:
        for name, params in PIPELINE_VARIANTS:
            arm = {"duration": 62.0, "rate": 25.0, "sensor_model": "mtx", "trunk_motion_deg": trunk_deg,
                   "trunk_period": trunk_period, "trunk_sensor": True}
            doc = {
                "scenario": {"name": "tune", "repetitions": 3, "seed": 99, "initial_orientation": "static"},
                "sources": [{"name": "synthetic-arm", "label": m, "params": dict(arm, motion=m)} for m in TRAINING],
                "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
                "constraints": [{"name": "ball-joint-acc", "params": params},
                                {"name": "2dof-heading", "after": "ball-joint-acc"}],
                "body_model": {"name": "upper-limb", "params": {"trunk": True, "joints": {
                    "elbow": {"type": "2dof", "axes": [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]},
                    "shoulder": {"type": "spherical", "centers": [[-0.15, -0.17, -0.08], [-0.15, 0.0, -0.045]]}}}},
            }
            result = compare(doc, registry=build_registry(autoload=False))
            values: dict[tuple[str, str], list[float]] = {}
            for outcome in result.outcomes:
                if outcome.estimator != "kf + ball-joint-acc + 2dof-heading" or not outcome.ok:
                    continue
                for m in outcome.metrics:
                    values.setdefault((m.target, m.metric), []).append(m.value)
            shoulder, elbow, elbow_in_trunk, wrist_in_trunk = (
                scale * float(np.mean(values.get(key, [math.nan]))) for key, scale in (
                    (("shoulder", "rms_relative_heading"), 1.0), (("elbow", "rms_relative_heading"), 1.0),
                    (("elbow_in_trunk", "rms_position"), 1e3), (("wrist_in_trunk", "rms_position"), 1e3)))
            print(f"{trunk_deg:4g}°/{trunk_period:g} s {name:24} {shoulder:8.2f}° {elbow:6.2f}° "
                  f"{elbow_in_trunk:12.1f} mm {wrist_in_trunk:12.1f} mm", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=None,
                        help="seeds (default 1-5; 1 2 with --tune)")
    parser.add_argument("--tune", action="store_true", help="the training table the defaults were chosen from")
    args = parser.parse_args(argv)
    if args.tune:
        _tune(args.seeds or [1, 2])
        _tune_pipeline()
        return
    args.seeds = args.seeds or [1, 2, 3, 4, 5]
    print("relative heading across the shoulder, RMS over 60 s (estimated centres: from 20 s on)")
    print(f"{'seed':>4} {'6D alone':>9} {'declared centres':>17} {'estimated centres':>18}")
    centres = []
    for seed in args.seeds:
        rec, q = _trial(seed, 12.0)
        declared = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=_joints(rec, True))
        estimated = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=_joints(rec, False))
        window = round(20.0 * rec.rate)
        cells = [f"{_rms_deg(rec, r.orientations, first):16.2f}°" if r.ok else f"{'failed':>17}"
                 for r, first in ((declared, 0), (estimated, window))]
        print(f"{seed:4} {_rms_deg(rec, q):8.2f}° {cells[0]} {cells[1]:>18}")
        fits = {}
        for joint, (parent, child, kind) in {"shoulder": ("trunk", "upper_arm", "spherical"),
                                             "elbow": ("upper_arm", "forearm", "2dof")}.items():
            a, b = rec.sensors[parent], rec.sensors[child]
            fits[joint] = estimate_joint_center(a.gyr, a.acc, b.gyr, b.acc, rec.rate, joint_type=kind)
        centres.append((seed, rec, fits))
    print("\njoint centres from the whole minute, error in mm (parent sensor, child sensor); upper-arm length")
    print(f"{'seed':>4} {'shoulder':>14} {'elbow':>14} {'upper arm':>12}")
    for seed, rec, fits in centres:
        cells = []
        for joint, fit in fits.items():
            true_a, true_b = (np.asarray(c) for c in rec.meta["joint_centers"][joint])
            cells.append(f"{1e3 * np.linalg.norm(fit.center_parent - true_a):6.1f} "
                         f"{1e3 * np.linalg.norm(fit.center_child - true_b):6.1f}" if fit.ok else "failed")
        length = "failed"
        if fits["shoulder"].ok and fits["elbow"].ok:
            error = segment_length(fits["shoulder"].center_child, fits["elbow"].center_parent) \
                - rec.meta["true_segment_lengths"]["upper_arm"]
            length = f"{1e3 * error:+8.1f} mm"
        print(f"{seed:4} {cells[0]:>14} {cells[1]:>14} {length:>12}")
    rec, q = _trial(args.seeds[0], 0.0)
    still = BallJointAcc().apply(rec.sensors, q, rate=rec.rate, joints=_joints(rec, True))
    print(f"\nstill trunk (seed {args.seeds[0]}): {'; '.join(still.failures) or 'no failure reported'}")
    _positions(rec.meta["joint_centers"]["shoulder"])


def _positions(shoulder_centers) -> None:
    doc = {
        "scenario": {"name": "shoulder", "repetitions": 5, "seed": 11, "initial_orientation": "static"},
        "sources": [{"name": "synthetic-arm", "label": "arm",
                     "params": {"motion": "joint_exercise", "duration": 60.0, "trunk_motion_deg": 12.0,
                                "trunk_period": 4.0, "trunk_sensor": True}}],
        "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
        "constraints": [{"name": "ball-joint-acc", "label": "shoulder"}],
        # the elbow declared too, so that the forearm is carried with the upper arm
        "body_model": {"name": "upper-limb", "params": {"trunk": True, "joints": {
            "shoulder": {"type": "spherical", "centers": [list(c) for c in shoulder_centers]},
            "elbow": {"type": "2dof", "axes": [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]}}}},
    }
    result = compare(doc, registry=build_registry(autoload=False))
    values: dict[tuple[str, str, str], list[float]] = {}
    for outcome in result.outcomes:
        for m in outcome.metrics if outcome.ok else ():
            if m.metric in ("rms_position", "rms_relative_heading"):
                values.setdefault((outcome.estimator, m.metric, m.target), []).append(m.value)
    print("\nthrough compare (5 repetitions, mean [min-max]):")
    for estimator in ("kf", "kf + shoulder"):
        cells = []
        for metric, target, scale, unit in (("rms_position", "elbow_in_trunk", 1e3, "mm"),
                                            ("rms_position", "wrist_in_trunk", 1e3, "mm"),
                                            ("rms_relative_heading", "shoulder", 1.0, "°"),
                                            ("rms_relative_heading", "elbow", 1.0, "°")):
            v = scale * np.asarray(values.get((estimator, metric, target), [np.nan]))
            cells.append(f"{target} {v.mean():.1f} [{v.min():.1f}-{v.max():.1f}] {unit}")
        print(f"  {estimator:14} " + "; ".join(cells))


if __name__ == "__main__":
    main()

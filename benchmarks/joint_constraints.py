"""The joint constraints' defaults on the training motions, and where the methods fail.

Run from the repository root after installing fusionlab::

    python benchmarks/joint_constraints.py                  # both tables (~2 min)
    python benchmarks/joint_constraints.py --repetitions 1  # a shorter run
    python benchmarks/joint_constraints.py --only failures  # the second table alone

Table 1, the training motions. The defaults of ``hinge-heading`` and ``2dof-heading``
(:mod:`fusionlab.constraints.heading`) were chosen on these simulated motions, never
on those ``scenarios/joint_constraints.toml`` reports (``drink``, ``elevation``): the
activities ``reach`` and ``hand_to_mouth`` and the ``joint_exercise``, three MTx-like
6D sensors (trunk, upper arm, forearm; the MTx error model on all three, a trunk
leaning ±10°), 62 s at 25 Hz, the Zhou-Hu KF alone and with the elbow's 2-DoF heading
correction. Printed: the elbow's RMS relative heading error (deg), mean over the
repetitions, with each default and with one parameter changed at a time.

Table 2, the failure modes, each on the motion that provokes it: a hinge axis to be
estimated from a motion that does not excite the joint (only the elbow moving, the
arm still) — the run fails with the reason; a wrong axis (the flexion axis declared
20° off) — enough windows pass the residual limit for the wrong axis to be followed;
a 2-DoF elbow declared as a hinge — its windows are rejected and the heading is left
nearly uncorrected; a fast motion (the joint exercise at 2.5× its
speed, T = 2 s) — the filters' inclination errors grow. Printed: the elbow's relative
heading with and without the constraint, or the failure.
"""

from __future__ import annotations

import argparse
import math
import warnings
from typing import Any

from fusionlab.errors import FusionlabWarning
from fusionlab.runner import compare
from fusionlab.scenario import parse_scenario

TRAINING = ("reach", "hand_to_mouth", "joint_exercise")
ELBOW_2DOF = {"type": "2dof", "axes": [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]}
ARM = {"duration": 62.0, "rate": 25.0, "sensor_model": "mtx", "trunk_motion_deg": 10.0, "trunk_period": 6.0,
       "trunk_sensor": True}
#: One parameter changed at a time against the defaults.
VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("defaults", {}),
    ("window 8 s, tau 5 s, drift 2°/s (the reference's)", {"window": 8.0, "tau": 5.0, "max_drift_deg_s": 2.0}),
    ("window 4 s", {"window": 4.0}),
    ("tau 3 s", {"tau": 3.0}),
    ("max_residual 0.2", {"max_residual": 0.2}),
    ("euler constraint only", {"constraints": "euler"}),
    ("gyro constraint only", {"constraints": "gyro"}),
)


def document(sources: list[dict[str, Any]], elbow: dict[str, Any], constraint: str,
             params: dict[str, Any], repetitions: int) -> dict[str, Any]:
    return {
        "scenario": {"name": "joint-constraints-benchmark", "repetitions": repetitions, "seed": 77,
                     "initial_orientation": "static"},
        "sources": sources,
        "estimators": [{"name": "zhou-hu-kf", "label": "kf"}],
        "constraints": [{"name": constraint, "label": "c", "params": params}],
        "body_model": {"name": "upper-limb", "params": {"trunk": True, "joints": {"elbow": elbow}}},
        "metrics": {"include": ["rms_relative_heading"]},
    }


def elbow_heading(result: Any, source: str, estimator: str) -> float:
    values = [m.value for o in result.outcomes if o.source == source and o.estimator == estimator and o.ok
              for m in o.metrics if m.target == "elbow" and m.metric == "rms_relative_heading"]
    return sum(values) / len(values) if values else math.nan


def training_table(repetitions: int) -> None:
    sources = [{"label": m, "name": "synthetic-arm", "params": {"motion": m, **ARM}} for m in TRAINING]
    print(f"Table 1: elbow rms_relative_heading (deg), zhou-hu-kf + 2dof-heading, mean of {repetitions}")
    print(f"{'variant':<52}" + "".join(f"{m:>16}" for m in TRAINING))
    alone = None
    for label, params in VARIANTS:
        result = compare(parse_scenario(document(sources, ELBOW_2DOF, "2dof-heading", params, repetitions)))
        if alone is None:
            alone = [elbow_heading(result, m, "kf") for m in TRAINING]
            print(f"{'zhou-hu-kf alone':<52}" + "".join(f"{v:>16.2f}" for v in alone))
        print(f"{label:<52}" + "".join(f"{elbow_heading(result, m, 'kf + c'):>16.2f}" for m in TRAINING))


def failure_table(repetitions: int) -> None:
    hinge_ex = {"motion": "joint_exercise", **ARM, "motion_params": {"pronation_deg": 0.0}}
    tilted = [[0.0, math.sin(math.radians(20.0)), -math.cos(math.radians(20.0))], [1.0, 0.0, 0.0]]
    cases = [
        ("axis estimated, only the elbow moving", {"motion": "flexion_extension", **ARM},
         {"type": "hinge", "axes": "estimate"}, "hinge-heading"),
        ("axis estimated, the arm still", {"motion": "static", **ARM}, {"type": "hinge", "axes": "estimate"},
         "hinge-heading"),
        ("axis estimated, hinge joint exercise (excited)", hinge_ex, {"type": "hinge", "axes": "estimate"},
         "hinge-heading"),
        ("2-DoF, flexion axis declared 20° off", {"motion": "joint_exercise", **ARM},
         {"type": "2dof", "axes": tilted}, "2dof-heading"),
        ("2-DoF elbow declared a hinge", {"motion": "joint_exercise", **ARM},
         {"type": "hinge", "axes": [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]}, "hinge-heading"),
        ("2-DoF, joint exercise (T = 5 s)", {"motion": "joint_exercise", **ARM}, ELBOW_2DOF, "2dof-heading"),
        ("2-DoF, joint exercise 2.5x as fast (T = 2 s)", {"motion": "joint_exercise", **ARM, "period": 2.0}, ELBOW_2DOF, "2dof-heading"),
    ]
    print(f"\nTable 2: where the methods fail (zhou-hu-kf, elbow rms_relative_heading deg, mean of {repetitions})")
    print(f"{'case':<48}{'alone':>8}{'+ method':>10}")
    for label, source, elbow, constraint in cases:
        doc = document([{"label": "s", "name": "synthetic-arm", "params": source}], elbow, constraint, {},
                       repetitions)
        result = compare(parse_scenario(doc))
        runs = [o for o in result.outcomes if o.estimator == "kf + c"]
        failed = [o for o in runs if not o.ok]
        if failed:
            note = f"FAILED: {failed[0].error[:110]}"
        else:
            note = ""
        print(f"{label:<48}{elbow_heading(result, 's', 'kf'):>8.2f}{elbow_heading(result, 's', 'kf + c'):>10.2f}  "
              f"{note}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repetitions", type=int, default=3)
    parser.add_argument("--only", choices=("training", "failures"))
    args = parser.parse_args()
    warnings.simplefilter("ignore", FusionlabWarning)  # a failing case is reported in its row
    if args.only != "failures":
        training_table(args.repetitions)
    if args.only != "training":
        failure_table(args.repetitions)


if __name__ == "__main__":
    main()

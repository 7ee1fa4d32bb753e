"""The shoulder across methods: RMS relative heading (trunk sensor → upper-arm sensor) over
60 s of the simulated arm (``joint_exercise``, trunk leaning 12° every 4 s, 25 Hz; ideal
sensors, and MTx-like sensors with seeds 1-3), from each sensor's zhou-hu-kf (6D) orientations, for
fusionlab's ``ball-joint-acc`` and dfjimu's MEKF-acc and MAP-acc through this plugin, with
the declared shoulder centres; then the shoulder centre estimated by fusionlab
(Seel et al. 2014, first 20 s) and by dfjimu's ``estimate_lever_arms`` (whole recording).
Run: ``python plugins/fusionlab-dfjimu/shoulder_table.py``."""

from __future__ import annotations

import math

import numpy as np
from fusionlab_dfjimu.ball_joint import DfjimuAcc, advanced, load_dfjimu

from fusionlab.analysis import metrics
from fusionlab.constraints import SensorJoint
from fusionlab.constraints.ball_joint import BallJointAcc
from fusionlab.constraints.joint_center import estimate_joint_center
from fusionlab.estimators.zhou_hu import ZhouHuKF
from fusionlab.kinematics.joints import Joint
from fusionlab.runner import estimate_sensors
from fusionlab.sources.synthetic.source import SyntheticArmSource

METHODS = {
    "ball-joint-acc": BallJointAcc,
    "dfjimu-acc (mekf)": DfjimuAcc,
    "dfjimu-acc (map, 0.005 rad/s)": lambda: DfjimuAcc(solver="map", gyr_noise_std=0.005),
}


def _rms_deg(truth: dict[str, np.ndarray], out: dict[str, np.ndarray]) -> float:
    e = metrics.relative_heading_error(out["trunk"], truth["trunk"], out["upper_arm"], truth["upper_arm"])
    return math.degrees(float(np.sqrt(np.mean(e ** 2))))


def main() -> None:
    dfjimu = load_dfjimu()
    print(f"{'sensors':7} {'seed':4} {'6D alone':>9} " + " ".join(f"{m:>30}" for m in METHODS))
    centres = []
    for model, seeds in (("ideal", (1,)), ("mtx", (1, 2, 3))):  # ideal sensors: every seed is the same
        for seed in seeds:
            source = SyntheticArmSource(motion="joint_exercise", duration=60.0, sensor_model=model,
                                        trunk_motion_deg=12.0, trunk_period=4.0, trunk_sensor=True)
            rec = next(iter(source.recordings([seed])))
            q = estimate_sensors(ZhouHuKF(), rec, "static")
            true_c = [np.asarray(c, dtype=float) for c in rec.meta["joint_centers"]["shoulder"]]
            joints = (SensorJoint(Joint("shoulder", "spherical", "trunk", "upper_arm", centers=true_c),
                                  "trunk", "upper_arm"),)
            truth = rec.truth.sensor_orientations
            cells = []
            for factory in METHODS.values():
                result = factory().apply(rec.sensors, q, rate=rec.rate, joints=joints)
                cells.append(f"{_rms_deg(truth, result.orientations):29.2f}°" if result.ok else f"{'failed':>30}")
            print(f"{model:7} {seed:4} {_rms_deg(truth, q):8.2f}° " + " ".join(cells))
            a, b = rec.sensors["trunk"], rec.sensors["upper_arm"]
            window = round(20.0 * rec.rate)
            fit = estimate_joint_center(a.gyr[:window], a.acc[:window], b.gyr[:window], b.acc[:window], rec.rate)
            r1, r2 = dfjimu.estimate_lever_arms(advanced(a.gyr), advanced(b.gyr), a.acc, b.acc, rec.rate)
            centres.append((model, seed, fit, -np.asarray(r1), -np.asarray(r2), true_c))
    print("\nshoulder centre error, mm (trunk sensor, upper-arm sensor)")
    print(f"{'sensors':7} {'seed':4} {'fusionlab (first 20 s)':>26} {'dfjimu (60 s)':>20}")
    for model, seed, fit, c_a, c_b, (true_a, true_b) in centres:
        ours = (f"{1e3 * np.linalg.norm(fit.center_parent - true_a):10.1f} {1e3 * np.linalg.norm(fit.center_child - true_b):6.1f}"
                if fit.ok else "failed")
        theirs = f"{1e3 * np.linalg.norm(c_a - true_a):10.1f} {1e3 * np.linalg.norm(c_b - true_b):6.1f}"
        print(f"{model:7} {seed:4} {ours:>26} {theirs:>20}")


if __name__ == "__main__":
    main()

"""Each of qmt 0.2.4's heading-correction constraints on the conformance kit's simulated
elbows (inputs 30° off and drifting 0.2°/s): RMS relative heading after 15 s, or qmt's
failure. Run: ``python plugins/fusionlab-qmt/constraints_table.py``."""

from __future__ import annotations

import math

import numpy as np
from fusionlab_qmt.heading import QmtHeading

from fusionlab.analysis import metrics
from fusionlab.testing.chain_signals import chain_signal
from fusionlab.testing.constraint_checks import offset_inputs


def main() -> None:
    for kind, constraints in (("hinge", ("euler_1d", "1d_corr", "euler_2d", "proj")),
                              ("2dof", ("euler", "gyro", "combined"))):
        s = chain_signal(kind)
        q = offset_inputs(s, QmtHeading())
        for constraint in constraints:
            result = QmtHeading(constraint=constraint).apply(s.imu, q, rate=s.rate, joints=s.joints)
            if result.failures:
                print(f"{kind:6} {constraint:9} {result.failures[0]}")
                continue
            e = metrics.relative_heading_error(q["upper_arm"], s.truth["upper_arm"], result.orientations["forearm"],
                                               s.truth["forearm"])
            first = round(15 * s.rate)
            print(f"{kind:6} {constraint:9} {math.degrees(float(np.sqrt(np.mean(e[first:] ** 2)))):.2f}°")


if __name__ == "__main__":
    main()

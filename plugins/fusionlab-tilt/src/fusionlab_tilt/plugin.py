"""Hook implementations: what this plugin contributes to fusionlab.

The target is a lazy ``"module:Class"`` string, so listing fusionlab's components
does not import the filter module.
"""

from __future__ import annotations

from fusionlab.hookspecs import Register, hookimpl


@hookimpl
def fusionlab_register_estimators(register: Register) -> None:
    register(
        "tilt-complementary",
        "fusionlab_tilt.filter:TiltComplementary",
        "Fixed-gain complementary tilt filter: exact gyro propagation, inclination pulled "
        "towards the accelerometer's at a rate `gain` (1/s).",
    )

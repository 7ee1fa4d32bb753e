"""Hook implementations: what this plugin contributes to fusionlab.

The target is a lazy ``"module:Class"`` string, so listing fusionlab's components
imports neither :mod:`fusionlab_imufusion.filter` nor ``imufusion``.
"""

from __future__ import annotations

from fusionlab.hookspecs import Register, hookimpl


@hookimpl
def fusionlab_register_estimators(register: Register) -> None:
    register(
        "imufusion",
        "fusionlab_imufusion.filter:ImuFusion",
        "x-io Fusion AHRS (imufusion 1.3.3), ENU adapter: gain, acceleration and magnetic "
        "rejection; 6D or 9D (`use_magnetometer`).",
    )

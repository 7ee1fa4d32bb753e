"""Hook implementations: what this plugin contributes to fusionlab.

Targets are lazy ``"module:Class"`` strings, so listing fusionlab's components
imports neither :mod:`fusionlab_vqf.filters` nor ``vqf``.
"""

from __future__ import annotations

from fusionlab.hookspecs import Register, hookimpl


@hookimpl
def fusionlab_register_estimators(register: Register) -> None:
    register(
        "vqf",
        "fusionlab_vqf.filters:Vqf",
        "VQF (Laidig & Seel 2023): gyro bias estimation, rest detection, magnetic "
        "disturbance rejection; 6D or 9D (`use_magnetometer`).",
    )
    register(
        "vqf-basic",
        "fusionlab_vqf.filters:VqfBasic",
        "BasicVQF: VQF's inclination and heading corrections without bias estimation, "
        "rest detection or disturbance rejection.",
    )
    register(
        "vqf-offline",
        "fusionlab_vqf.filters:VqfOffline",
        "offlineVQF: VQF's non-causal (forward-backward) variant; batch only.",
    )

"""Compiled kernels of the estimators' sample loops (numba).

The readable estimators are the reference implementations: fusionlab's own
(:mod:`fusionlab.estimators.zhou_hu`, :mod:`fusionlab.estimators.strapdown`) and
the ``ahrs`` filters behind :mod:`fusionlab.estimators.ahrs_filters`. Each kernel
module repeats one of them on plain floats, and the estimator runs it in
``estimate`` (and, where the module has a ``step``, in ``update``) with the same
numbers: ``tests/test_kernels.py`` and ``tests/test_ahrs_kernels.py`` check every
kernel against its reference to 1e-9 in the quaternion components. An estimator
whose parameters a kernel cannot reproduce runs its reference; its ``backend_``
says which ran (``"kernel"`` or ``"reference"``). The joint-constraint method
``ball-joint-acc`` has its kernel beside it
(:mod:`fusionlab.constraints.ball_joint_kernel`, checked against its per-sample
filter by ``tests/test_constraint_kernels.py``), loaded the same way.

numba is a dependency of fusionlab, so the kernels are on by default. Nothing
here imports numba when fusionlab is imported: :data:`AVAILABLE` only looks for
the package, and a kernel module (which imports numba and compiles on its first
call, caching the machine code next to the module) is imported by :func:`load`
when an estimator first needs it.

Set the environment variable ``FUSIONLAB_NO_KERNELS=1`` (before fusionlab is
imported) to run the reference everywhere, for example to time it.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import warnings
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["AVAILABLE", "KERNELS", "REASON", "as_input", "load", "status"]

#: Kernel modules, by name: those of this package, and the joint-constraint
#: methods' (which live beside their references in :mod:`fusionlab.constraints`).
KERNELS = (
    "zhou_hu_kernel",
    "strapdown_kernel",
    "madgwick_kernel",
    "mahony_kernel",
    "ekf_kernel",
    "complementary_kernel",
    "ball_joint_kernel",
)
_ELSEWHERE = {"ball_joint_kernel": "fusionlab.constraints.ball_joint_kernel"}


def _probe() -> tuple[bool, str]:
    if os.environ.get("FUSIONLAB_NO_KERNELS", "").strip() not in ("", "0"):
        return False, "disabled by FUSIONLAB_NO_KERNELS"
    if importlib.util.find_spec("numba") is None:
        return False, "numba is not installed (pip install numba)"
    return True, ""


#: True when the estimators use the compiled kernels. Tests and tools
#: may set it to False to force the reference implementation.
AVAILABLE: bool
#: Why the kernels are not in use ("" when they are).
REASON: str
AVAILABLE, REASON = _probe()


def load(name: str) -> ModuleType | None:
    """The kernel module ``name`` (one of :data:`KERNELS`), or ``None`` if not in use.

    The first call imports numba. If that import fails (a numba build that does
    not match the installed numpy, for example), a warning names the cause,
    :data:`AVAILABLE` becomes False and every estimator keeps to its reference.
    """
    global AVAILABLE, REASON
    if name not in KERNELS:
        raise ValueError(f"unknown kernel module {name!r}; known: {', '.join(KERNELS)}")
    if not AVAILABLE:
        return None
    try:
        return importlib.import_module(_ELSEWHERE.get(name, f"{__name__}.{name}"))
    except ImportError as exc:
        AVAILABLE = False
        REASON = f"importing numba failed: {exc}"
        warnings.warn(
            f"fusionlab's compiled kernels are off ({REASON}); using the reference "
            "implementations (same results, slower)",
            RuntimeWarning,
            stacklevel=2,
        )
        return None


def as_input(a: ArrayLike) -> NDArray[np.float64]:
    """``a`` as a writable C-contiguous float64 array (copied only if it is not one).

    numba compiles one machine-code specialisation per array type, and read-only
    or strided arrays are other types: a kernel always given this form compiles
    once (recordings hold read-only arrays).
    """
    arr = np.ascontiguousarray(a, dtype=np.float64)
    return arr if arr.flags.writeable else arr.copy()


def status() -> str:
    """One line saying whether the kernels are in use, for tools and benchmarks."""
    if not AVAILABLE:
        return f"compiled kernels: off ({REASON}); the estimators run their references"
    from importlib.metadata import PackageNotFoundError, version

    try:
        numba_version = version("numba")
    except PackageNotFoundError:
        numba_version = "unknown version"
    return f"compiled kernels: on (numba {numba_version})"

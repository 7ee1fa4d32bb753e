"""Regenerate the replay test files in this directory (see README.md).

Run from the repository root: ``python tests/data/replay/make_excerpts.py``. The
output is deterministic (seeded); the files are committed, so tests never run this.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import scipy.io

from fusionlab.data import broad_sample_trials

HERE = Path(__file__).resolve().parent
LEGACY_COLUMNS = [
    "Counter",
    "Acc_X",
    "Acc_Y",
    "Acc_Z",
    "Gyr_X",
    "Gyr_Y",
    "Gyr_Z",
    "Mag_X",
    "Mag_Y",
    "Mag_Z",
    "Quat_w",
    "Quat_x",
    "Quat_y",
    "Quat_z",
]
MT_MANAGER_COLUMNS = [
    "PacketCounter",
    "SampleTimeFine",
    "Acc_X",
    "Acc_Y",
    "Acc_Z",
    "Gyr_X",
    "Gyr_Y",
    "Gyr_Z",
    "Mag_X",
    "Mag_Y",
    "Mag_Z",
    "Quat_q0",
    "Quat_q1",
    "Quat_q2",
    "Quat_q3",
]

# -- BROAD .mat excerpt --------------------------------------------------------------

BROAD_TRIAL = "02_undisturbed_slow_rotation_B.hdf5"
BROAD_START = 11300  # one second around the start of the movement phase (sample 11449)
BROAD_COUNT = 286


def broad_excerpt() -> None:
    src = next(p for p in broad_sample_trials() if p.name == BROAD_TRIAL)
    sl = slice(BROAD_START, BROAD_START + BROAD_COUNT)
    with h5py.File(src, "r") as h5:
        variables = {
            name: np.asarray(h5[name][sl])
            for name in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "opt_pos", "movement")
        }
        variables["sampling_rate"] = float(np.asarray(h5.attrs["sampling_rate"]))
        info = h5.attrs["info"]
    info = info.decode() if isinstance(info, bytes) else str(info)
    variables["info"] = info + f"\nExcerpt: samples {BROAD_START}..{BROAD_START + BROAD_COUNT - 1}"
    scipy.io.savemat(HERE / "broad_02_excerpt.mat", variables, do_compression=True)


# -- Xsens ASCII exports modelled on real MT Manager files -------------------------------

G = 9.81
DIP = math.radians(67.0)  # magnetic inclination in the Netherlands (Xsens' home)
# the earth field in ENU (magnetic north on +y), normalised to 1 a.u. as the MTx does
MAG_ENU = np.array([0.0, math.cos(DIP), -math.sin(DIP)])
# rotation matrices taking ENU coordinates to the export's global frame
ENU_TO = {
    "ENU": np.eye(3),
    "NWU": np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "NED": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
}


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i] = r[j, j] = c
    r[i, j], r[j, i] = -s, s
    return r


def _quat(r: np.ndarray) -> np.ndarray:
    """w-first unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    t = np.trace(r)
    if t > 0:
        w = math.sqrt(1.0 + t) / 2.0
        q = [
            w,
            (r[2, 1] - r[1, 2]) / (4 * w),
            (r[0, 2] - r[2, 0]) / (4 * w),
            (r[1, 0] - r[0, 1]) / (4 * w),
        ]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        v = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) / 2.0
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[k, j] - r[j, k]) / (4 * v)
        q[1 + i] = v
        q[1 + j] = (r[j, i] + r[i, j]) / (4 * v)
        q[1 + k] = (r[k, i] + r[i, k]) / (4 * v)
    q = np.array(q)
    return q if q[0] >= 0 else -q


def motion(n: int, rate: float, seed: int, frame: str):
    """A sensor held tilted, turning slowly about the vertical (rows of acc, gyr, mag, quat)."""
    rng = np.random.default_rng(seed)
    yaw_rate = 0.35  # rad/s about world up
    rows = []
    for k in range(n):
        t = k / rate
        r = _rot(2, 0.6 + yaw_rate * t) @ _rot(1, 0.12) @ _rot(0, -0.08)  # ENU <- S
        acc = r.T @ np.array([0.0, 0.0, G]) + rng.normal(0, 0.012, 3)
        gyr = r.T @ np.array([0.0, 0.0, yaw_rate]) + rng.normal(0, 0.004, 3)
        mag = r.T @ MAG_ENU + rng.normal(0, 0.003, 3)
        q = _quat(ENU_TO[frame] @ r)  # the export's q_GS
        rows.append((acc, gyr, mag, q))
    return rows


def xsens_legacy() -> None:
    """MTx era: 4 comment lines, 'Counter', Quat_w..z, NWU, rows led by a space and a trailing tab."""
    rate = 100.0
    head = [
        "// Start Time: 0",
        "// Sample rate: 100.0Hz",
        "// Scenario: 4.9",
        "// Firmware Version: 2.5.1",
        "\t".join(LEGACY_COLUMNS),
    ]
    body = []
    for k, (acc, gyr, mag, q) in enumerate(motion(12, rate, 1, "NWU")):
        cells = [f"{40211 + k}"] + [f"{v:.6f}" for v in (*acc, *gyr, *mag, *q)]
        body.append(" " + "\t".join(cells) + "\t")
    (HERE / "xsens_legacy.txt").write_text("\n".join(head + body) + "\n")


def xsens_mtmanager() -> None:
    """MT Software Suite 4.x: 5 comment lines, PacketCounter wrapping 65535 -> 0, SampleTimeFine."""
    rate = 100.0
    head = [
        "// Start Time: Unknown",
        "// Update Rate: 100.0Hz",
        "// Filter Profile: human (46.1)",
        "// Option Flags: AHS Disabled ICC Disabled",
        "// Firmware Version: 4.0.2",
        "\t".join(MT_MANAGER_COLUMNS),
    ]
    body = []
    for k, (acc, gyr, mag, q) in enumerate(motion(12, rate, 2, "ENU")):
        counter = (65530 + k) % 65536
        stf = 1234567 + 100 * k  # 10 kHz ticks
        body.append(
            "\t".join([f"{counter}", f"{stf}"] + [f"{v:.6f}" for v in (*acc, *gyr, *mag, *q)])
        )
    (HERE / "xsens_mtmanager.txt").write_text("\n".join(head + body) + "\n")


def xsens_mtmanager2022() -> None:
    """MT Manager 2022 (MTw2): 12 comment lines, coordinate system NED."""
    rate = 100.0
    head = [
        "// General information:",
        "//  MT Manager version: 2022.2.0",
        "//  XDA version: 2022.2.0 build 7381 rev 114798",
        "// Device information:",
        "//  DeviceId: 00B4D6D1",
        "//  ProductCode: MTW2-3A7G6",
        "//  Firmware Version: 4.6.0",
        "//  Hardware Version: 2.0.0",
        "// Device settings:",
        "//  Filter Profile: human(46.1)",
        "//  Update Rate: 100.0Hz",
        "// Coordinate system: NED",
        "\t".join(MT_MANAGER_COLUMNS),
    ]
    body = []
    for k, (acc, gyr, mag, q) in enumerate(motion(12, rate, 3, "NED")):
        body.append(
            "\t".join(
                [f"{812 + k}", f"{48213300 + 100 * k}"]
                + [f"{v:.6f}" for v in (*acc, *gyr, *mag, *q)]
            )
        )
    (HERE / "xsens_mtmanager2022.txt").write_text("\n".join(head + body) + "\n")


if __name__ == "__main__":
    broad_excerpt()
    xsens_legacy()
    xsens_mtmanager()
    xsens_mtmanager2022()

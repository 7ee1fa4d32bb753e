"""fusionlab: comparative research on inertial motion capture of the human arm.

Conventions used everywhere inside fusionlab (adapters convert at the edges):

* quaternions are scalar-first ``(w, x, y, z)``, Hamilton product, and rotate
  sensor-frame vectors into the world frame (sensor-to-world);
* the world frame is ENU (x east, y north, z up) unless a source says otherwise;
* units are rad/s, m/s² (specific force: a sensor at rest, z up, reads +9.81 on z),
  µT, metres and seconds.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fusionlab")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

__all__ = ["__version__"]

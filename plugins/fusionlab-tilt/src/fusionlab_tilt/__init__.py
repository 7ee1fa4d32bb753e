"""fusionlab-tilt: an example third-party fusionlab plugin.

It contributes one estimator, ``tilt-complementary``
(:class:`fusionlab_tilt.filter.TiltComplementary`), registered through the
``fusionlab.plugins`` entry point ``tilt`` -> :mod:`fusionlab_tilt.plugin`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fusionlab-tilt")
except PackageNotFoundError:  # imported from a source tree without installation
    __version__ = "0+unknown"

__all__ = ["__version__"]

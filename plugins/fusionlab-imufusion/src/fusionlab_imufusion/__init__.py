"""fusionlab-imufusion: the x-io Fusion AHRS as a fusionlab estimator.

It contributes ``imufusion`` (:class:`fusionlab_imufusion.filter.ImuFusion`),
registered through the ``fusionlab.plugins`` entry point ``imufusion`` ->
:mod:`fusionlab_imufusion.plugin`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fusionlab-imufusion")
except PackageNotFoundError:  # imported from a source tree without installation
    __version__ = "0+unknown"

__all__ = ["__version__"]

"""fusionlab-vqf: the VQF orientation filters as fusionlab estimators.

It contributes ``vqf`` (:class:`fusionlab_vqf.filters.Vqf`), ``vqf-basic``
(:class:`fusionlab_vqf.filters.VqfBasic`) and ``vqf-offline``
(:class:`fusionlab_vqf.filters.VqfOffline`), registered through the
``fusionlab.plugins`` entry point ``vqf`` -> :mod:`fusionlab_vqf.plugin`.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("fusionlab-vqf")
except PackageNotFoundError:  # imported from a source tree without installation
    __version__ = "0+unknown"

__all__ = ["__version__"]

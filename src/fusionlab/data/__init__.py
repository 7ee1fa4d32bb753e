"""Sample data shipped with fusionlab.

``broad/`` holds four trials of the BROAD benchmark (Laidig, Caruso, Cereatti, Seel,
"BROAD — A Benchmark for Robust Inertial Orientation Estimation", Data 6(7), 2021,
doi:10.3390/data6070072; CC BY 4.0), unmodified, with their licence and the
dataset's trial list. Read a trial with :func:`fusionlab.sources.broad.load_broad_trial`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ..errors import InputDataError

__all__ = ["broad_sample_dir", "broad_sample_trials"]


def broad_sample_dir() -> Path:
    """Directory of the shipped BROAD sample trials.

    Returns
    -------
    The directory holding the ``*.hdf5`` trials, ``LICENSE``, ``README.md`` and
    ``trials.json``.

    Raises
    ------
    InputDataError
        If the package was installed without its data files, or in a form (a zip
        archive) that has no directory on disk.
    """
    root = resources.files(__name__).joinpath("broad")
    path = Path(str(root))
    if not path.is_dir():
        raise InputDataError(
            "the BROAD sample data are not installed as a directory",
            where=str(root),
            hint="install fusionlab from a source tree or wheel that includes package data",
        )
    return path


def broad_sample_trials() -> list[Path]:
    """Paths of the shipped BROAD trials (``*.hdf5``), sorted by trial number."""
    return sorted(broad_sample_dir().glob("*.hdf5"))

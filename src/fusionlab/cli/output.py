"""Where the command line writes its files: checked before a run, never lost after one.

:func:`prepare_output_dir` runs before anything is computed, so that an ``--out``
naming an existing file, a path under a file or a directory that cannot be
written fails in a second with a message, not after an hour of runs.
:func:`save_results` writes a finished run; if that still fails (the disk filled
up, the directory went away), it saves the results to a fallback directory and
says where, so a finished run is never lost.
"""

from __future__ import annotations

import tempfile
from datetime import datetime
from pathlib import Path
from typing import Any

from ..errors import FusionlabError, ParameterError


def prepare_output_dir(path: Path, *, option: str = "--out") -> Path:
    """Create ``path`` (and its parents) if missing and check that files can be written in it.

    Raises
    ------
    ParameterError
        ``path`` is an existing file, lies under a file, cannot be created or cannot
        be written; the message names the path and the option.
    """
    where = f"{option} {path}"
    if path.exists() and not path.is_dir():
        raise ParameterError("is an existing file, not a directory", where=where,
                             hint="give a directory: it is created if missing, and files in it are replaced")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise ParameterError(f"cannot write into this directory: {_reason(exc)}", where=where,
                             hint="choose a directory you can write to") from None
    return path


def save_results(result: Any, out: Path) -> tuple[Path, list[Path], str | None]:
    """Write ``result`` (a :class:`fusionlab.analysis.results.ScenarioResult`) into ``out``, or
    elsewhere.

    Returns ``(directory, paths, problem)``: where the files went, the files, and
    ``None`` — or, when ``out`` could not be written, why, with ``directory`` the
    fallback directory (:func:`fallback_dir`) that holds the results instead.

    Raises
    ------
    FusionlabError
        Neither ``out`` nor any fallback directory could be written.
    """
    try:
        return out, result.write(out), None
    except OSError as exc:
        problem = f"could not write the results into {out}: {_reason(exc)}"
    tried = []
    for parent in (Path.cwd(), Path(tempfile.gettempdir())):
        try:
            directory = fallback_dir(parent, result.scenario.name)
            return directory, result.write(directory), problem
        except OSError as exc:
            tried.append(f"{parent} ({_reason(exc)})")
    raise FusionlabError(f"{problem}; no fallback directory could be written either: {'; '.join(tried)}",
                         hint="the tables printed above are all that is left of this run")


def fallback_dir(parent: Path, name: str) -> Path:
    """A new directory ``parent/fusionlab-results-<name>-<date>-<time>-<random>``."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("._") or "scenario"
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(tempfile.mkdtemp(prefix=f"fusionlab-results-{safe}-{stamp}-", dir=parent))


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)

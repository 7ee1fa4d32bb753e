"""Parameter tuning with held-out evaluation: BROAD's "TAGP" rule, done fairly.

BROAD (Laidig et al., Data 6(7), 2021) compares filters with *trial-agnostic
global parameters* (TAGP): one parameter set per filter, the one minimising the
mean error over all trials. Chosen and scored on the same trials, that error is
optimistic. This module reports it next to two honest numbers:

* **default** — the scenario's own parameters, mean error over all trials;
* **tuned, in-sample** — TAGP chosen on all trials and scored on the same trials
  (optimistic, labelled as such);
* **tuned, held-out** — for each fold of a leave-one-trial-out or k-fold split by
  trial, TAGP chosen on the fold's training trials only and scored on its held-out
  trials; the mean over folds of the held-out error.

How it runs. Every *cell* — one estimator (registry name), one full parameter set,
one trial — is computed exactly once per :func:`tune` call (identical cells of
different search spaces, and the default parameters when they are also a
candidate, are shared), in parallel over a :class:`~concurrent.futures.ProcessPoolExecutor`.
A cell's value is the objective (:class:`Objective`) of one run:
:func:`fusionlab.runner.estimate_sensors`, then :func:`fusionlab.runner.evaluate_run`.
The folds then only *look up* cells; the numbers do not depend on the number of
worker processes, bit for bit.

Why the held-out error never uses a trial the tuning saw. The choice for a fold is
made by :func:`select_tagp`, which receives a :class:`TrialView` built from the
training trials' cells only; the held-out error is computed by
:func:`mean_error` from a second, separate view built from the held-out trials'
cells only. A view holds no other trial's values and raises
:class:`TrialAccessError` when asked for one; it records every trial it was asked
for, and :class:`FoldResult` reports both records (``tuning_trials_used``,
``held_out_trials_used``) so that anyone can check that they are disjoint.

Tie-breaking (deterministic): a candidate's score is the plain mean of its cells
over the view's trials; the lowest score wins; exactly equal scores go to the
candidate listed first (grid order: the Cartesian product in the order the
parameters are written, the last one varying fastest; list order as written). A
candidate with a non-finite cell on any of the trials (a failed run, an undefined
metric) has a NaN score and ranks after every finite one; if no candidate has a
finite score, :class:`TuningError` is raised.

TOML form (parsed by :func:`parse_tuning`, key paths in every message)::

    [tuning]
    metric = "rms_inclination"          # a fusionlab.analysis.metrics.METRICS name
    targets = ["upper_arm"]             # optional; default: every target reporting it
    validation = "k-fold"               # or "leave-one-out" (default)
    folds = 3                           # k-fold only
    seed = 0                            # k-fold assignment
    workers = 2                         # optional; default os.cpu_count()
    pool = true                         # optional: tune once on every source's trials together

    [tuning.estimators.kf]              # an estimator label of the scenario
    grid = { acc_noise = [0.005, 0.02, 0.08] }

    [tuning.estimators.madgwick]
    list = [{}, { gain = 0.01 }, { gain = 0.1 }]   # {} = the scenario's parameters

Parameters a search space does not mention keep the scenario's values.

By default each source of the scenario is tuned on its own trials; with
``pool = true`` the trials of all sources form one set (:class:`PooledTrials`,
trial names prefixed by the source label), so that one parameter set is chosen
for, and held-out folds drawn from, real and simulated data together
(:func:`scenario_trial_sets`).
"""

from __future__ import annotations

import itertools
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import runner
from ..errors import FusionlabError, InputDataError, ParameterError, ScenarioError
from ..recording import Recording
from ..registry import Registry, get_registry
from ..scenario import params as P
from ..scenario.model import INITIAL_ORIENTATIONS, ComponentSpec
from .metrics import JOINT_TARGETS, METRICS, SEGMENT_TARGETS, MetricValue

__all__ = [
    "POOLED",
    "EstimatorTuning",
    "FileTrials",
    "Fold",
    "FoldResult",
    "Objective",
    "PooledTrials",
    "RecordingTrials",
    "SearchSpace",
    "SourceTrials",
    "TrialAccessError",
    "TrialRow",
    "TrialSet",
    "TrialView",
    "TuningError",
    "TuningResult",
    "TuningSpec",
    "Validation",
    "make_folds",
    "mean_error",
    "parse_tuning",
    "scenario_trial_sets",
    "select_tagp",
    "tune",
]

Scheme = Literal["leave-one-out", "k-fold"]
SCHEMES: tuple[str, ...] = ("leave-one-out", "k-fold")
OnProgress = Callable[[int, int], None]


class TuningError(FusionlabError):
    """Tuning that cannot produce a choice (for example: every candidate failed)."""


class TrialAccessError(TuningError):
    """A phase asked for a trial it is not allowed to see."""


# -- the typed spec ---------------------------------------------------------------------


@dataclass(frozen=True)
class Objective:
    """What tuning minimises.

    Attributes
    ----------
    metric:
        A :data:`fusionlab.analysis.metrics.METRICS` name (``"rms_inclination"``, deg).
    targets:
        Targets whose values are averaged into a trial's value: sensor names
        (orientation-only runs) or segments/joints (with a body model). Empty: every
        target that reports ``metric``.

    A trial's value is the mean of ``metric`` over the targets; an error over
    trials is the mean of the trials' values.
    """

    metric: str = "rms_inclination"
    targets: tuple[str, ...] = ()

    def value(self, metrics: Sequence[MetricValue]) -> float:
        """The objective of one run's metrics; :class:`TuningError` if a target is missing."""
        found = {m.target: m.value for m in metrics if m.metric == self.metric}
        if self.targets:
            missing = [t for t in self.targets if t not in found]
            if missing:
                reported = ", ".join(map(repr, found)) or "none"
                raise TuningError(
                    f"metric {self.metric!r} is not reported for target(s) "
                    f"{', '.join(map(repr, missing))}; reported: {reported}"
                )
            values = [found[t] for t in self.targets]
        else:
            if not found:
                raise TuningError(f"no target reports metric {self.metric!r}")
            values = list(found.values())
        return float(np.mean(values))


@dataclass(frozen=True)
class SearchSpace:
    """The candidate parameter sets of one estimator.

    Attributes
    ----------
    label:
        The estimator's label in the scenario (results are keyed by it).
    name:
        Registered estimator name (``"zhou-hu-kf"``).
    base_params:
        The scenario's parameters; every candidate starts from them.
    candidates:
        One mapping per candidate of the parameters it sets (the searched values
        only), in search order.
    key_path:
        Where the space came from in a scenario file, for messages.
    """

    label: str
    name: str
    base_params: Mapping[str, Any] = field(default_factory=dict)
    candidates: tuple[Mapping[str, Any], ...] = ()
    key_path: str = ""

    @classmethod
    def grid(
        cls,
        label: str,
        name: str,
        grid: Mapping[str, Sequence[Any]],
        base_params: Mapping[str, Any] | None = None,
        key_path: str = "",
    ) -> SearchSpace:
        """The Cartesian product of ``grid`` (param -> values), last parameter fastest."""
        keys = list(grid)
        combos = itertools.product(*(list(grid[k]) for k in keys))
        return cls(
            label,
            name,
            dict(base_params or {}),
            tuple(dict(zip(keys, c, strict=True)) for c in combos),
            key_path,
        )

    @property
    def param_sets(self) -> tuple[dict[str, Any], ...]:
        """The full constructor arguments of each candidate (base overridden by the candidate)."""
        return tuple({**self.base_params, **c} for c in self.candidates)


@dataclass(frozen=True)
class Validation:
    """How trials are split for the held-out error.

    Attributes
    ----------
    scheme:
        ``"leave-one-out"`` (one fold per trial) or ``"k-fold"``.
    folds:
        k, for ``"k-fold"`` (2 ≤ k ≤ number of trials); ``None`` for leave-one-out.
    seed:
        Seed of the k-fold assignment (see :func:`make_folds`).
    """

    scheme: Scheme = "leave-one-out"
    folds: int | None = None
    seed: int = 0


@dataclass(frozen=True)
class TuningSpec:
    """A parsed ``[tuning]`` table: search spaces, objective, validation, workers, and
    whether the sources' trials are pooled (see the module docstring)."""

    spaces: tuple[SearchSpace, ...]
    objective: Objective = Objective()
    validation: Validation = Validation()
    workers: int | None = None
    pool: bool = False


@dataclass(frozen=True)
class Fold:
    """One split: ``train`` and ``held_out`` are disjoint tuples of trial names."""

    index: int
    train: tuple[str, ...]
    held_out: tuple[str, ...]

    def __post_init__(self) -> None:
        if set(self.train) & set(self.held_out):
            raise ValueError(f"fold {self.index}: train and held-out trials overlap")


def make_folds(trials: Sequence[str], validation: Validation = Validation()) -> tuple[Fold, ...]:
    """Split trial names into folds.

    Leave-one-out: fold ``i`` holds out ``trials[i]``. k-fold: the trial indices are
    permuted with ``numpy.random.default_rng(seed).permutation(n)`` and position
    ``j`` of the permutation goes to fold ``j mod k``, so fold sizes differ by at
    most one and the assignment depends only on (trial order, k, seed). Within a
    fold, trials keep their order in ``trials``.

    Raises
    ------
    ParameterError
        Fewer than two trials, duplicate names, or k outside 2..n.
    """
    names = tuple(trials)
    n = len(names)
    if len(set(names)) != n:
        raise ParameterError("trial names must be unique")
    if n < 2:
        raise ParameterError(f"held-out evaluation needs at least 2 trials, got {n}")
    if validation.scheme == "leave-one-out":
        groups = [[i] for i in range(n)]
    elif validation.scheme == "k-fold":
        k = validation.folds
        if isinstance(k, bool) or not isinstance(k, int) or not 2 <= k <= n:
            raise ParameterError(
                f"folds must be an integer in 2..{n} (the number of trials), got {k!r}"
            )
        perm = np.random.default_rng(validation.seed).permutation(n)
        groups = [sorted(int(i) for i in perm[f::k]) for f in range(k)]
    else:
        raise ParameterError(
            f"unknown validation scheme {validation.scheme!r}; expected one of {SCHEMES}"
        )
    folds = []
    for f, held in enumerate(groups):
        hs = set(held)
        folds.append(
            Fold(f, tuple(names[i] for i in range(n) if i not in hs), tuple(names[i] for i in held))
        )
    return tuple(folds)


# -- trial sets (picklable loaders) -----------------------------------------------------------


class TrialSet(ABC):
    """Named trials that a worker process can load by name. Must be picklable."""

    @property
    @abstractmethod
    def names(self) -> tuple[str, ...]:
        """The trial names, in order (unique)."""

    @abstractmethod
    def load(self, name: str) -> Recording:
        """The recording of trial ``name``."""

    def _index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputDataError(f"no trial named {name!r}") from None


class RecordingTrials(TrialSet):
    """Trials held in memory, named by ``Recording.name`` (pickled whole to workers)."""

    def __init__(self, recordings: Iterable[Recording]):
        recs = tuple(recordings)
        names = tuple(r.name for r in recs)
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise InputDataError(
                f"trial names must be unique; repeated: {', '.join(map(repr, dup))}"
            )
        self._recordings = recs
        self._names = names

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    def load(self, name: str) -> Recording:
        return self._recordings[self._index(name)]


class SourceTrials(TrialSet):
    """The recordings of a source, regenerated where they are needed.

    Trial ``i`` is named ``f"{label}#{i}"``. A stochastic source is asked for
    ``recordings([seeds[i]])`` (the :class:`~fusionlab.sources.base.Source`
    contract: one reproducible recording per seed); a deterministic one for
    ``recordings(seeds)``, skipping to the ``i``-th.

    Parameters
    ----------
    source:
        The source class (importable at module level, so that it pickles).
    params:
        Its constructor arguments.
    seeds:
        The seeds, one per repetition.
    label:
        Prefix of the trial names (default: the class name).
    """

    def __init__(
        self,
        source: type,
        params: Mapping[str, Any] | None = None,
        seeds: Sequence[int] = (0,),
        label: str | None = None,
    ):
        self.source = source
        self.params = dict(params or {})
        self.seeds = tuple(int(s) for s in seeds)
        self.label = label or source.__name__
        count = source(**self.params).count(list(self.seeds))
        self._names = tuple(f"{self.label}#{i}" for i in range(count))

    @classmethod
    def from_spec(
        cls, spec: ComponentSpec, seeds: Sequence[int], registry: Registry | None = None
    ) -> SourceTrials:
        """From a scenario's source entry (its label prefixes the trial names)."""
        reg = registry or get_registry()
        return cls(reg.load("source", spec.name), spec.params, seeds, spec.label)

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    def load(self, name: str) -> Recording:
        i = self._index(name)
        src = self.source(**self.params)
        if getattr(src, "stochastic", False):
            it = iter(src.recordings([self.seeds[i]]))
        else:
            it = itertools.islice(iter(src.recordings(list(self.seeds))), i, None)
        try:
            return next(it)
        except StopIteration:
            raise InputDataError(
                f"source {self.label!r} yielded no recording for trial {name!r}"
            ) from None


class PooledTrials(TrialSet):
    """Several trial sets as one (their names must not collide; a worker loads a trial
    from the set that has it). Picklable when its parts are."""

    def __init__(self, parts: Sequence[TrialSet]):
        self.parts = tuple(parts)
        names = tuple(n for part in self.parts for n in part.names)
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise InputDataError(
                f"pooled trial names must be unique; repeated: {', '.join(map(repr, dup))}"
            )
        self._names = names

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    def load(self, name: str) -> Recording:
        for part in self.parts:
            if name in part.names:
                return part.load(name)
        raise InputDataError(f"no trial named {name!r}")


#: Key of a pooled tuning result (``ScenarioResult.tuning``), where a per-source one
#: is keyed by the source label.
POOLED = "all sources"


def scenario_trial_sets(
    scenario: Any, seeds: Sequence[int], registry: Registry | None = None
) -> dict[str, TrialSet]:
    """The trial sets a scenario's ``[tuning]`` runs on: one per source (keyed by its
    label), or with ``pool = true`` one set of all of them (keyed :data:`POOLED`)."""
    reg = registry or get_registry()
    per_source = {
        spec.label: SourceTrials.from_spec(spec, seeds, reg) for spec in scenario.sources
    }
    if scenario.tuning is not None and scenario.tuning.pool:
        return {POOLED: PooledTrials(list(per_source.values()))}
    return dict(per_source)


def _read_by_suffix(path: Path) -> Recording:
    if path.suffix.lower() in (".hdf5", ".h5"):
        from ..sources.broad import load_broad_trial

        return load_broad_trial(path)
    from ..recording_io import load_recording

    return load_recording(path)


class FileTrials(TrialSet):
    """One trial per file, named by the file stem, read in the process that needs it.

    Parameters
    ----------
    paths:
        The files (stems must be unique).
    reader:
        A module-level function ``path -> Recording``; default: BROAD HDF5
        (``.hdf5``/``.h5``, :func:`fusionlab.sources.broad.load_broad_trial`) or a
        fusionlab ``.npz`` (:func:`fusionlab.recording_io.load_recording`) by suffix.
    """

    def __init__(
        self,
        paths: Iterable[str | os.PathLike[str]],
        reader: Callable[[Path], Recording] | None = None,
    ):
        self.paths = tuple(Path(p) for p in paths)
        self.reader = reader or _read_by_suffix
        names = tuple(p.stem for p in self.paths)
        if len(set(names)) != len(names):
            raise InputDataError("trial file stems must be unique")
        self._names = names

    @property
    def names(self) -> tuple[str, ...]:
        return self._names

    def load(self, name: str) -> Recording:
        return self.reader(self.paths[self._index(name)])


# -- guarded access to cell values ----------------------------------------------------------------


class TrialView:
    """The cell values of one estimator on a fixed set of trials, and nothing else.

    Built from the cells of the allowed trials only (the values of other trials are
    not copied in); :meth:`value` raises :class:`TrialAccessError` for any other
    trial and records every trial it is asked for in :attr:`touched`.

    Parameters
    ----------
    values:
        (candidate index, trial name) -> value, for at least the allowed trials.
    trials:
        The trials this view may serve, in order.
    n_candidates:
        Number of candidates.
    phase:
        Name of the phase using the view (for messages).
    """

    def __init__(
        self,
        values: Mapping[tuple[int, str], float],
        trials: Sequence[str],
        n_candidates: int,
        phase: str,
    ):
        self.trials = tuple(trials)
        self.n_candidates = n_candidates
        self.phase = phase
        allowed = set(self.trials)
        self._values = {k: v for k, v in values.items() if k[1] in allowed}
        self._touched: set[str] = set()

    @property
    def touched(self) -> frozenset[str]:
        """Trials the phase asked for so far."""
        return frozenset(self._touched)

    def value(self, candidate: int, trial: str) -> float:
        if trial not in self.trials:
            raise TrialAccessError(
                f"the {self.phase} phase may not use trial {trial!r}; "
                f"it sees only {', '.join(map(repr, self.trials))}"
            )
        self._touched.add(trial)
        return self._values[(candidate, trial)]


def mean_error(view: TrialView, candidate: int) -> float:
    """Plain mean of one candidate's values over all the view's trials (NaN propagates)."""
    return float(np.mean([view.value(candidate, t) for t in view.trials]))


def select_tagp(view: TrialView) -> tuple[int, float]:
    """TAGP: the candidate with the lowest mean over the view's trials, and that mean.

    Ties go to the lowest candidate index; NaN means rank last (module docstring).

    Raises
    ------
    TuningError
        If no candidate has a finite mean.
    """
    scores = [mean_error(view, c) for c in range(view.n_candidates)]
    finite = [(s, c) for c, s in enumerate(scores) if math.isfinite(s)]
    if not finite:
        raise TuningError(f"no candidate has a finite error on the {view.phase} trials")
    best, index = min(finite)  # equal scores: min compares the index next, lowest wins
    return index, best


# -- results ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialRow:
    """One trial's value under one parameter set.

    ``kind`` is ``"default"`` (scenario parameters), ``"in-sample"`` (TAGP on all
    trials) or ``"held-out"`` (the fold's choice, on a trial that fold held out);
    ``fold`` is the fold index for held-out rows, else ``None``; ``params`` are the
    searched parameters of the candidate (empty for the default).
    """

    estimator: str
    kind: Literal["default", "in-sample", "held-out"]
    trial: str
    fold: int | None
    params: Mapping[str, Any]
    value: float


@dataclass(frozen=True)
class FoldResult:
    """One fold: the choice made on its training trials and its held-out error.

    ``tuning_trials_used`` and ``held_out_trials_used`` are what the two guarded
    views recorded (:class:`TrialView.touched`).
    """

    fold: Fold
    choice: int
    params: Mapping[str, Any]
    train_error: float
    held_out_error: float
    tuning_trials_used: frozenset[str]
    held_out_trials_used: frozenset[str]


@dataclass(frozen=True)
class EstimatorTuning:
    """Everything tuning found for one estimator (errors in the metric's unit).

    Attributes
    ----------
    label, name:
        Estimator label and registered name.
    default_params:
        The scenario's parameters (full constructor arguments).
    default_error:
        Mean over all trials with ``default_params``.
    in_sample_choice, in_sample_params, in_sample_error:
        TAGP on all trials, scored on the same trials — optimistic.
    held_out_error:
        Mean over folds of each fold's held-out error.
    folds:
        Per fold.
    candidates:
        The searched parameters of each candidate (see :class:`SearchSpace`).
    candidate_errors:
        Each candidate's mean over all trials.
    values:
        ``values[c][j]``: candidate ``c`` on trial ``j`` of :attr:`TuningResult.trials`.
    failures:
        ``(candidate index or -1 for the default, trial, reason)`` of failed runs.
    rows:
        Per-trial rows (default, in-sample and held-out).
    """

    label: str
    name: str
    default_params: Mapping[str, Any]
    default_error: float
    in_sample_choice: int
    in_sample_params: Mapping[str, Any]
    in_sample_error: float
    held_out_error: float
    folds: tuple[FoldResult, ...]
    candidates: tuple[Mapping[str, Any], ...]
    candidate_errors: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    failures: tuple[tuple[int, str, str], ...]
    rows: tuple[TrialRow, ...]


@dataclass(frozen=True)
class TuningResult:
    """The outcome of :func:`tune`; ``cells`` is how many runs were computed."""

    objective: Objective
    validation: Validation
    trials: tuple[str, ...]
    folds: tuple[Fold, ...]
    estimators: tuple[EstimatorTuning, ...]
    cells: int

    def estimator(self, label: str) -> EstimatorTuning:
        for e in self.estimators:
            if e.label == label:
                return e
        raise KeyError(label)


# -- cell computation --------------------------------------------------------------------------


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return (type(value).__name__, value)


# (estimator name, frozen constructor arguments with the signature's defaults filled in, trial):
# ``{}`` and ``{"gain": <its default>}`` are the same cell
_Key = tuple[str, Any, str]


@dataclass(frozen=True)
class _Context:
    trials: TrialSet
    initial_orientation: str
    body_cls: type | None
    body_params: Mapping[str, Any]
    objective: Objective


_WORKER: dict[str, Any] = {}


def _init_worker(ctx: _Context) -> None:
    _WORKER["ctx"] = ctx
    _WORKER["cache"] = {}


def _run_job(
    ctx: _Context,
    cache: dict[str, Recording],
    trial: str,
    cells: Sequence[tuple[type, Mapping[str, Any]]],
) -> list[tuple[float, str | None]]:
    """Values of (estimator class, params) cells on one trial; failures give (NaN, reason)."""
    rec = cache.get(trial)
    if rec is None:
        cache.clear()  # jobs arrive trial by trial: keep only the current recording
        rec = cache[trial] = ctx.trials.load(trial)
    out: list[tuple[float, str | None]] = []
    for cls, params in cells:
        try:
            est = cls(**params)
            sensor_q = runner.estimate_sensors(est, rec, ctx.initial_orientation)
            body = ctx.body_cls(**ctx.body_params) if ctx.body_cls is not None else None
            out.append((ctx.objective.value(runner.evaluate_run(rec, sensor_q, body)), None))
        except Exception as exc:  # noqa: BLE001 - a failing run is a NaN cell with its reason
            out.append((float("nan"), runner.describe_error(exc)))
    return out


def _worker_job(
    trial: str, cells: Sequence[tuple[type, Mapping[str, Any]]]
) -> list[tuple[float, str | None]]:
    return _run_job(_WORKER["ctx"], _WORKER["cache"], trial, cells)


def _compute(
    ctx: _Context,
    work: Mapping[str, list[tuple[_Key, type, Mapping[str, Any]]]],
    workers: int,
    on_progress: OnProgress | None,
) -> dict[_Key, tuple[float, str | None]]:
    total = sum(len(v) for v in work.values())
    done = 0
    results: dict[_Key, tuple[float, str | None]] = {}
    if on_progress:
        on_progress(0, total)
    # jobs: each trial's cells, cut into batches so that there are ~4 jobs per worker
    jobs: list[tuple[str, list[tuple[_Key, type, Mapping[str, Any]]]]] = []
    target_jobs = max(1, 4 * workers)
    per_trial = max(1, math.ceil(target_jobs / max(1, len(work))))
    for trial, cells in work.items():
        size = max(1, math.ceil(len(cells) / per_trial))
        jobs += [(trial, cells[i : i + size]) for i in range(0, len(cells), size)]

    def store(
        batch: list[tuple[_Key, type, Mapping[str, Any]]], values: list[tuple[float, str | None]]
    ) -> None:
        nonlocal done
        for (key, _, _), v in zip(batch, values, strict=True):
            results[key] = v
        done += len(batch)
        if on_progress:
            on_progress(done, total)

    if workers <= 1 or len(jobs) <= 1:
        cache: dict[str, Recording] = {}
        for trial, batch in jobs:
            store(batch, _run_job(ctx, cache, trial, [(c, p) for _, c, p in batch]))
        return results
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), initializer=_init_worker, initargs=(ctx,)
    ) as pool:
        pending = {
            pool.submit(_worker_job, trial, [(c, p) for _, c, p in batch]): batch
            for trial, batch in jobs
        }
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                store(pending.pop(fut), fut.result())
    return results


def tune(
    spec: TuningSpec,
    trials: TrialSet,
    *,
    initial_orientation: str = "static",
    body_model: ComponentSpec | None = None,
    registry: Registry | None = None,
    workers: int | None = None,
    on_progress: OnProgress | None = None,
) -> TuningResult:
    """Tune every search space of ``spec`` on ``trials`` and evaluate it held-out.

    Parameters
    ----------
    spec:
        Search spaces, objective, validation (see :class:`TuningSpec`).
    trials:
        The trials, loaded by name where they are used (:class:`TrialSet`).
    initial_orientation:
        How estimators start (``Scenario.initial_orientation``).
    body_model:
        Body model of the scenario, or ``None`` for orientation-only metrics.
    registry:
        Component registry (default: the process-wide one).
    workers:
        Worker processes; default ``spec.workers``, else ``os.cpu_count()``. With 1,
        everything runs in this process. Results do not depend on it.
    on_progress:
        Called as ``on_progress(done, total)`` (cells) in this process, starting
        with ``(0, total)``.

    Returns
    -------
    A :class:`TuningResult`; :class:`EstimatorTuning` per search space, in order.
    """
    if initial_orientation not in INITIAL_ORIENTATIONS:
        raise ParameterError(
            f"initial_orientation must be one of {INITIAL_ORIENTATIONS}, "
            f"got {initial_orientation!r}"
        )
    reg = registry or get_registry()
    names = trials.names
    folds = make_folds(names, spec.validation)
    n_workers = workers if workers is not None else (spec.workers or os.cpu_count() or 1)
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ParameterError(f"workers must be a positive integer, got {n_workers!r}")
    for s in spec.spaces:
        if not s.candidates:
            raise ParameterError(f"search space of {s.label!r} has no candidates")

    body_cls = reg.load("body_model", body_model.name) if body_model is not None else None
    ctx = _Context(
        trials,
        initial_orientation,
        body_cls,
        dict(body_model.params) if body_model is not None else {},
        spec.objective,
    )

    # unique cells, trial-major; each space's candidates (and default) map to keys
    work: dict[str, list[tuple[_Key, type, Mapping[str, Any]]]] = {t: [] for t in names}
    seen: set[_Key] = set()
    keys_of: list[
        tuple[list[Any], Any]
    ] = []  # per space: (candidate frozen params, default frozen)
    for s in spec.spaces:
        cls = reg.load("estimator", s.name)
        defaults = {
            n: p.default for n, p in P.signature_params(cls).items() if p.default is not p.empty
        }
        cand_frozen = [_freeze({**defaults, **p}) for p in s.param_sets]
        default_frozen = _freeze({**defaults, **s.base_params})
        keys_of.append((cand_frozen, default_frozen))
        for params, fz in [
            *zip(s.param_sets, cand_frozen, strict=True),
            (dict(s.base_params), default_frozen),
        ]:
            for t in names:
                key = (s.name, fz, t)
                if key not in seen:
                    seen.add(key)
                    work[t].append((key, cls, params))
    cells = _compute(ctx, work, n_workers, on_progress)

    out = []
    for s, (cand_frozen, default_frozen) in zip(spec.spaces, keys_of, strict=True):
        out.append(_summarise(s, names, folds, cells, cand_frozen, default_frozen))
    return TuningResult(spec.objective, spec.validation, names, folds, tuple(out), len(cells))


def tune_scenario(
    scenario: Any,
    plan: runner.Plan,
    *,
    registry: Registry | None = None,
    progress: Callable[[str], Any] | None = None,
) -> dict[str, TuningResult]:
    """Run a scenario's ``[tuning]`` on each of its sources' trials, or on all of them
    pooled with ``pool = true`` (:func:`tune`, :func:`scenario_trial_sets`).

    Parameters
    ----------
    scenario:
        A :class:`~fusionlab.scenario.Scenario` whose ``tuning`` is set.
    plan:
        Its plan (the seeds of the trials).
    registry:
        Component registry (default: the process-wide one).
    progress:
        ``progress(description)`` -> a context manager giving ``on_progress(done,
        total)`` for one source's tuning, or ``None``.

    Returns
    -------
    Source label (or :data:`POOLED`) -> :class:`TuningResult`, in the scenario's source order.
    """
    from contextlib import nullcontext

    reg = registry or get_registry()
    out = {}
    for key, trials in scenario_trial_sets(scenario, plan.seeds, reg).items():
        context = progress(f"tuning on {key}") if progress is not None else nullcontext(None)
        with context as on_progress:
            out[key] = tune(scenario.tuning, trials, initial_orientation=scenario.initial_orientation,
                            body_model=scenario.body_model, registry=reg, on_progress=on_progress)
    return out


def _summarise(
    s: SearchSpace,
    names: tuple[str, ...],
    folds: tuple[Fold, ...],
    cells: Mapping[_Key, tuple[float, str | None]],
    cand_frozen: list[Any],
    default_frozen: Any,
) -> EstimatorTuning:
    n_cand = len(s.candidates)
    values = {(c, t): cells[(s.name, fz, t)][0] for c, fz in enumerate(cand_frozen) for t in names}
    default_vals = [cells[(s.name, default_frozen, t)][0] for t in names]
    failures = [
        (c, t, cells[(s.name, fz, t)][1])
        for c, fz in enumerate(cand_frozen)
        for t in names
        if cells[(s.name, fz, t)][1] is not None
    ]
    failures += [
        (-1, t, cells[(s.name, default_frozen, t)][1])
        for t in names
        if cells[(s.name, default_frozen, t)][1] is not None
    ]

    def fail(exc: TuningError, phase: str) -> TuningError:
        reason = f"; first failure: {failures[0][2]}" if failures else ""
        return TuningError(f"estimator {s.label!r}: {exc.message} ({phase}){reason}")

    everything = TrialView(values, names, n_cand, "in-sample")
    try:
        choice, in_err = select_tagp(everything)
    except TuningError as exc:
        raise fail(exc, "in-sample") from None
    candidate_errors = tuple(
        mean_error(TrialView(values, names, n_cand, "in-sample"), c) for c in range(n_cand)
    )

    rows: list[TrialRow] = [
        TrialRow(s.label, "default", t, None, {}, v)
        for t, v in zip(names, default_vals, strict=True)
    ]
    rows += [
        TrialRow(s.label, "in-sample", t, None, dict(s.candidates[choice]), values[(choice, t)])
        for t in names
    ]
    fold_results = []
    for fold in folds:
        tuning_view = TrialView(values, fold.train, n_cand, "tuning")
        try:
            c, train_err = select_tagp(tuning_view)
        except TuningError as exc:
            raise fail(exc, f"fold {fold.index}") from None
        held_view = TrialView(values, fold.held_out, n_cand, "held-out")
        held_err = mean_error(held_view, c)
        rows += [
            TrialRow(
                s.label, "held-out", t, fold.index, dict(s.candidates[c]), held_view.value(c, t)
            )
            for t in fold.held_out
        ]
        fold_results.append(
            FoldResult(
                fold,
                c,
                dict(s.candidates[c]),
                train_err,
                held_err,
                tuning_view.touched,
                held_view.touched,
            )
        )
    return EstimatorTuning(
        label=s.label,
        name=s.name,
        default_params=dict(s.base_params),
        default_error=float(np.mean(default_vals)),
        in_sample_choice=choice,
        in_sample_params=dict(s.candidates[choice]),
        in_sample_error=in_err,
        held_out_error=float(np.mean([f.held_out_error for f in fold_results])),
        folds=tuple(fold_results),
        candidates=tuple(dict(c) for c in s.candidates),
        candidate_errors=candidate_errors,
        values=tuple(tuple(values[(c, t)] for t in names) for c in range(n_cand)),
        failures=tuple((c, t, str(r)) for c, t, r in failures),
        rows=tuple(rows),
    )


# -- parsing the TOML table ---------------------------------------------------------------------

_TUNING_KEYS = ("metric", "targets", "validation", "folds", "seed", "workers", "pool",
                "estimators")
_SPACE_KEYS = ("grid", "list")
_ORIENTATION_ONLY = ("rms_inclination", "rms_heading", "rms_total", "drift_angle")


class _Ctx:
    def __init__(self, file: str):
        self.file = file

    def error(self, key: str, message: str, hint: str | None = None) -> ScenarioError:
        return ScenarioError(message, where=f"{self.file}: {key}", hint=hint)

    def unknown(self, key: str, name: str, allowed: Sequence[str], what: str) -> ScenarioError:
        close = P.closest(name, allowed)
        hint = (
            f"did you mean {' or '.join(repr(c) for c in close)}?"
            if close
            else f"{what}: " + (", ".join(allowed) or "none")
        )
        return self.error(key, f"unknown {what.removesuffix('s')} {name!r}", hint)


def _show(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) < 40 else text[:37] + '...'}"


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def parse_tuning(
    table: Mapping[str, Any],
    *,
    estimators: Sequence[ComponentSpec],
    has_body_model: bool = False,
    registry: Registry | None = None,
    file: str = "<scenario>",
    key: str = "tuning",
) -> TuningSpec:
    """Validate a ``[tuning]`` table against the scenario's estimators.

    Parameters
    ----------
    table:
        The parsed TOML table (module docstring for its keys).
    estimators:
        The scenario's estimator entries (labels, names, parameters).
    has_body_model:
        Whether the scenario has a body model (which metrics are reported).
    registry:
        Component registry (default: the process-wide one).
    file, key:
        File name and key path prefix of messages.

    Raises
    ------
    ScenarioError
        Naming ``file: key.path`` and, for misspelt names, the closest valid one.
    """
    reg = registry or get_registry()
    ctx = _Ctx(file)
    if not isinstance(table, Mapping):
        raise ctx.error(key, f"expected a table [{key}], got {_show(table)}")
    for k in table:
        if k not in _TUNING_KEYS:
            raise ctx.unknown(f"{key}.{k}", k, _TUNING_KEYS, "keys")

    metric = table.get("metric", "rms_inclination")
    known = list(METRICS) if has_body_model else list(_ORIENTATION_ONLY)
    if not isinstance(metric, str) or metric not in known:
        hint_extra = "" if has_body_model or metric not in METRICS else " (without a body model)"
        close = P.closest(str(metric), known)
        raise ctx.error(
            f"{key}.metric",
            f"unknown metric {metric!r}{hint_extra}",
            f"did you mean {close[0]!r}?" if close else "valid: " + ", ".join(known),
        )
    targets = table.get("targets", [])
    if isinstance(targets, str):
        targets = [targets]
    if not isinstance(targets, list) or not all(isinstance(t, str) and t for t in targets):
        raise ctx.error(
            f"{key}.targets", f"expected an array of target names, got {_show(targets)}"
        )
    if has_body_model:
        valid_targets = (
            SEGMENT_TARGETS if METRICS[metric].applies_to == "segment" else JOINT_TARGETS
        )
        for i, t in enumerate(targets):
            if t not in valid_targets:
                raise ctx.unknown(
                    f"{key}.targets[{i}]", t, valid_targets, f"{METRICS[metric].applies_to}s"
                )
    objective = Objective(metric, tuple(targets))

    scheme = table.get("validation", "leave-one-out")
    if not isinstance(scheme, str) or scheme not in SCHEMES:
        raise ctx.unknown(f"{key}.validation", str(scheme), SCHEMES, "validation schemes")
    folds = table.get("folds")
    if scheme == "k-fold":
        if folds is None:
            raise ctx.error(key, "k-fold validation needs 'folds' (an integer ≥ 2)")
        if not _is_int(folds) or folds < 2:
            raise ctx.error(f"{key}.folds", f"expected an integer ≥ 2, got {_show(folds)}")
    elif folds is not None:
        raise ctx.error(
            f"{key}.folds",
            "'folds' only applies to validation = \"k-fold\"",
            "leave-one-out uses one fold per trial",
        )
    seed = table.get("seed", 0)
    if not _is_int(seed) or seed < 0:
        raise ctx.error(f"{key}.seed", f"expected a non-negative integer, got {_show(seed)}")
    workers = table.get("workers")
    if workers is not None and (not _is_int(workers) or workers < 1):
        raise ctx.error(f"{key}.workers", f"expected a positive integer, got {_show(workers)}")

    pool = table.get("pool", False)
    if not isinstance(pool, bool):
        raise ctx.error(f"{key}.pool", f"expected true or false, got {_show(pool)}")

    spaces_table = table.get("estimators")
    if spaces_table is None:
        raise ctx.error(
            key,
            "missing required table 'estimators'",
            f"add [{key}.estimators.<label>] with a grid or a list",
        )
    if not isinstance(spaces_table, Mapping) or not spaces_table:
        raise ctx.error(
            f"{key}.estimators",
            f"expected a non-empty table of estimator labels, got {_show(spaces_table)}",
        )
    by_label = {e.label: e for e in estimators}
    spaces = []
    for label, entry in spaces_table.items():
        path = f"{key}.estimators.{label}"
        if label not in by_label:
            raise ctx.unknown(path, label, list(by_label), "estimator labels")
        spaces.append(_parse_space(ctx, reg, by_label[label], entry, path))
    return TuningSpec(tuple(spaces), objective, Validation(scheme, folds, seed), workers,  # type: ignore[arg-type]
                      pool)


def _parse_space(
    ctx: _Ctx, reg: Registry, est: ComponentSpec, entry: Any, path: str
) -> SearchSpace:
    if not isinstance(entry, Mapping):
        raise ctx.error(path, f"expected a table with 'grid' or 'list', got {_show(entry)}")
    for k in entry:
        if k not in _SPACE_KEYS:
            raise ctx.unknown(f"{path}.{k}", k, _SPACE_KEYS, "keys")
    if len(entry) != 1:
        raise ctx.error(path, "needs exactly one of 'grid' or 'list'")
    cls = reg.load("estimator", est.name)
    schema = P.signature_params(cls)
    hints = P.type_hints(cls)
    base = dict(est.params)

    def coerce(pname: str, value: Any, where: str) -> Any:
        if pname not in schema:
            close = P.closest(pname, list(schema))
            hint = (
                f"did you mean {' or '.join(repr(c) for c in close)}?"
                if close
                else "parameters: " + (", ".join(schema) or "none")
            )
            raise ctx.error(where, f"{est.name} has no parameter {pname!r}", hint)
        try:
            return P.coerce(value, hints.get(pname, schema[pname].annotation))
        except P.ParamTypeError as exc:
            raise ctx.error(where, f"expected {exc.expected}, got {_show(value)}") from None

    def check(params: Mapping[str, Any], where: str) -> None:
        try:
            cls(**{**base, **params})
        except (ParameterError, ValueError, TypeError) as exc:
            raise ctx.error(
                where, exc.message if isinstance(exc, FusionlabError) else str(exc)
            ) from None

    if "grid" in entry:
        grid = entry["grid"]
        gpath = f"{path}.grid"
        if not isinstance(grid, Mapping) or not grid:
            raise ctx.error(
                gpath, f"expected a non-empty table param = [values], got {_show(grid)}"
            )
        coerced: dict[str, list[Any]] = {}
        for pname, values in grid.items():
            ppath = f"{gpath}.{pname}"
            if pname not in schema:
                coerce(pname, None, ppath)  # raises with the closest name
            if not isinstance(values, list) or not values:
                raise ctx.error(ppath, f"expected a non-empty array of values, got {_show(values)}")
            vals = []
            for j, v in enumerate(values):
                cv = coerce(pname, v, f"{ppath}[{j}]")
                if any(_freeze(cv) == _freeze(o) for o in vals):
                    raise ctx.error(f"{ppath}[{j}]", f"value {v!r} is listed twice")
                check({pname: cv}, f"{ppath}[{j}]")
                vals.append(cv)
            coerced[pname] = vals
        space = SearchSpace.grid(est.label, est.name, coerced, base, path)
        for c in space.candidates:  # combinations may break cross-parameter constraints
            check(c, gpath)
        return space

    items = entry["list"]
    lpath = f"{path}.list"
    if not isinstance(items, list) or not items or not all(isinstance(t, Mapping) for t in items):
        raise ctx.error(
            lpath, f"expected a non-empty array of parameter tables, got {_show(items)}"
        )
    candidates: list[dict[str, Any]] = []
    for i, t in enumerate(items):
        cand = {p: coerce(p, v, f"{lpath}[{i}].{p}") for p, v in t.items()}
        check(cand, f"{lpath}[{i}]")
        if any(_freeze({**base, **cand}) == _freeze({**base, **o}) for o in candidates):
            raise ctx.error(f"{lpath}[{i}]", "this parameter set is listed twice")
        candidates.append(cand)
    return SearchSpace(est.label, est.name, base, tuple(candidates), path)

"""The typed form of a scenario file.

A scenario names its sources, estimators and body model (each a registered
component with parameters), how many repetitions to run with which seed, how the
estimators are initialised, and which metrics to report. Loading
(:mod:`fusionlab.scenario.loader`) checks everything before anything runs and
expands parameter sweeps, so a :class:`Scenario` is always runnable.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

InitialOrientation = Literal["static", "accelerometer", "truth"]
INITIAL_ORIENTATIONS: tuple[str, ...] = ("static", "accelerometer", "truth")
#: How a reference from another frame is aligned before scoring (see
#: :func:`fusionlab.runner.align_reference`).
REFERENCE_ALIGNMENTS: tuple[str, ...] = ("none", "heading", "heading+sensor", "world", "world+sensor")
#: How a body model finds the sensors' mounts (see
#: :mod:`fusionlab.optical.calibration`).
SEGMENT_CALIBRATIONS: tuple[str, ...] = ("auto", "starting-pose", "reference-window", "reference-trial")
#: What the paired tests compare: every estimator against the baseline estimator on
#: each source, or every source (condition) against the baseline source for each
#: estimator (e.g. speeds, sensor placements), pairs matched by repetition.
PAIRINGS: tuple[str, ...] = ("estimators", "sources")


@dataclass(frozen=True)
class ComponentSpec:
    """One component as a scenario names it.

    Attributes
    ----------
    kind:
        ``"source"``, ``"estimator"``, ``"constraint"`` or ``"body_model"``.
    name:
        Registered component name (``"zhou-hu-kf"``).
    label:
        Column or row label in the results; unique within its kind.
    params:
        Keyword arguments for the component's constructor, already type-checked.
    key_path:
        Where it came from in the file (``"estimators[2]"``), for messages.
    body_model:
        Estimators only: the body model this estimator's runs use instead of the
        scenario's (set by a ``target = "body_model"`` sweep, which runs every
        estimator once per body-model variant), or ``None``.
    swept:
        The values a ``[[sweeps]]`` entry gave this component's parameters
        (parameter -> value); empty for a component no sweep expanded.
    base_label:
        The label as the file wrote it, before the sweep tags (``"kf"`` for
        ``"kf [gain=0.1]"``); empty for a component no sweep expanded (see
        :attr:`written_label`).
    constraints:
        Estimators only: the joint-constraint methods applied, in order, to this
        estimator's orientations before the body model (kind ``"constraint"``); a
        ``[[constraints]]`` entry adds one such estimator per estimator it applies
        to, labelled ``"<estimator> + <constraint>"``. Empty: the estimator alone.
    """

    kind: str
    name: str
    label: str
    params: Mapping[str, Any] = field(default_factory=dict)
    key_path: str = ""
    body_model: ComponentSpec | None = None
    swept: Mapping[str, Any] = field(default_factory=dict)
    base_label: str = ""
    constraints: tuple[ComponentSpec, ...] = ()

    @property
    def written_label(self) -> str:
        """The label before any sweep tag: :attr:`base_label`, or :attr:`label`."""
        return self.base_label or self.label


@dataclass(frozen=True)
class SweepSpec:
    """A parameter sweep: one labelled component run once per value.

    ``target`` is ``"estimators.<label>"``, ``"sources.<label>"`` or ``"body_model"``
    (every estimator is then run once per body-model variant).
    """

    target: str
    param: str
    values: tuple[Any, ...]
    key_path: str = ""


@dataclass(frozen=True)
class Scenario:
    """A validated scenario, sweeps expanded.

    Attributes
    ----------
    name, description:
        Free text for titles.
    path:
        The file it was loaded from (``None`` when built in code).
    repetitions:
        Seeds per stochastic source (a deterministic source yields its own trials).
    seed:
        Root seed; repetition ``i`` uses :func:`fusionlab.runner.repetition_seed`.
    initial_orientation:
        ``"static"`` (every estimator starts from the static calibration of the
        trial's still period), ``"accelerometer"`` (inclination of the first
        accelerometer sample, yaw 0) or ``"truth"`` (the true initial orientation).
    baseline:
        Estimator label the paired tests compare every other estimator against.
    paired:
        ``"estimators"`` (default): paired tests of each estimator against
        ``baseline`` within each source; ``"sources"``: of each source against
        ``baseline_source`` for each estimator (conditions such as speeds).
    baseline_source:
        Source label the ``paired = "sources"`` tests compare against (default:
        the first source).
    reference_alignment:
        ``"none"`` (default), or how the reference orientations are first aligned
        with each estimate by least squares over the trial (orientation-only
        scenarios): ``"heading"`` / ``"world"`` estimate a constant rotation of the
        reference's world frame (about the vertical only / any), ``"+sensor"`` also
        a constant sensor-to-marker rotation.
    segment_calibration:
        With a body model, how it finds each sensor's mount (and world heading):
        ``"starting-pose"`` from the declared starting pose over the still period;
        ``"reference-window"`` by fitting to the reference's segment orientations on
        each recording's calibration window only, scoring after it;
        ``"reference-trial"`` the same over the whole trial (optimistic);
        ``"auto"`` (default) the window for recordings that declare one (optical
        trials), else the starting pose.
    sources, estimators:
        Expanded component lists. ``estimators`` holds every estimator alone and,
        after it, the same estimator with each constraint chain that applies to it
        (:attr:`ComponentSpec.constraints`).
    constraints:
        The ``[[constraints]]`` entries as written: one method each (kind
        ``"constraint"``), labelled as the entry is.
    body_model:
        The body model, or ``None`` for orientation-only comparisons.
    metrics:
        Metric names to report (empty: all).
    sweeps:
        The sweeps as written (already applied to the lists above).
    tuning:
        The ``[tuning]`` table as a :class:`fusionlab.analysis.tuning.TuningSpec`, or ``None``.
    raw:
        The TOML document as read, for the results' provenance.
    """

    name: str
    description: str
    path: str | None
    repetitions: int
    seed: int
    initial_orientation: InitialOrientation
    baseline: str
    sources: tuple[ComponentSpec, ...]
    estimators: tuple[ComponentSpec, ...]
    body_model: ComponentSpec | None
    metrics: tuple[str, ...] = ()
    constraints: tuple[ComponentSpec, ...] = ()
    reference_alignment: str = "none"
    segment_calibration: str = "auto"
    paired: str = "estimators"
    baseline_source: str = ""
    sweeps: tuple[SweepSpec, ...] = ()
    tuning: Any = None
    raw: Mapping[str, Any] = field(default_factory=dict)

    def body_model_for(self, estimator: ComponentSpec) -> ComponentSpec | None:
        """The body model ``estimator``'s runs use (its own variant, or the scenario's)."""
        return estimator.body_model if estimator.body_model is not None else self.body_model

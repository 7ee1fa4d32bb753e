"""Load and validate scenario files.

Everything is checked before anything runs: unknown keys (with the closest valid
names), unknown components, unknown or misspelt parameters, wrong types (naming
the expected one) and out-of-range values (the component's own check, run by
constructing it once). Every message names the file and the key path, for example
``scenarios/x.toml: estimators[2].params.gain``.
"""

from __future__ import annotations

import itertools
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import FusionlabError, ParameterError, ScenarioError
from ..registry import Kind, Registry, get_registry
from . import params as P
from .model import (
    INITIAL_ORIENTATIONS,
    PAIRINGS,
    REFERENCE_ALIGNMENTS,
    SEGMENT_CALIBRATIONS,
    ComponentSpec,
    Scenario,
    SweepSpec,
)

_TOP_KEYS = ("scenario", "sources", "estimators", "constraints", "body_model", "metrics", "sweeps", "tuning")
_SCENARIO_KEYS = ("name", "description", "repetitions", "seed", "initial_orientation", "baseline",
                  "reference_alignment", "segment_calibration", "paired", "baseline_source")
_COMPONENT_KEYS = ("name", "label", "params")
_CONSTRAINT_KEYS = (*_COMPONENT_KEYS, "after", "estimators")
_SWEEP_KEYS = ("target", "param", "values")
_METRICS_KEYS = ("include",)


class _Ctx:
    def __init__(self, file: str):
        self.file = file

    def error(self, key: str, message: str, hint: str | None = None) -> ScenarioError:
        where = f"{self.file}: {key}" if key else self.file
        return ScenarioError(message, where=where, hint=hint)

    def check_keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], key: str) -> None:
        for k in table:
            if k not in allowed:
                close = P.closest(k, allowed)
                hint = f"did you mean {' or '.join(repr(c) for c in close)}?" if close else (
                    "valid keys: " + ", ".join(allowed)
                )
                raise self.error(f"{key}.{k}" if key else k, f"unknown key {k!r}", hint)

    def get(self, table: Mapping[str, Any], name: str, key: str, kind: type | tuple[type, ...],
            expected: str, default: Any = ...) -> Any:
        if name not in table:
            if default is ...:
                raise self.error(key, f"missing required key {name!r}")
            return default
        value = table[name]
        if not isinstance(value, kind) or (isinstance(value, bool) and bool not in _as_tuple(kind)):
            raise self.error(f"{key}.{name}" if key else name,
                             f"expected {expected}, got {_show(value)}")
        return value


def _as_tuple(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def _show(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) < 40 else text[:37] + '...'}"


def load_scenario(path: str | Path, *, registry: Registry | None = None) -> Scenario:
    """Read and validate the scenario file at ``path``."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError("file not found", where=str(p)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", where=str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read the file: {exc}", where=str(p)) from None
    return parse_scenario(data, file=str(p), registry=registry)


def parse_scenario(data: Mapping[str, Any], *, file: str = "<scenario>",
                   registry: Registry | None = None) -> Scenario:
    """Validate an already-parsed TOML document (see :func:`load_scenario`)."""
    reg = registry or get_registry()
    ctx = _Ctx(file)
    ctx.check_keys(data, _TOP_KEYS, "")

    head = ctx.get(data, "scenario", "", dict, "a table [scenario]", {})
    ctx.check_keys(head, _SCENARIO_KEYS, "scenario")
    name = ctx.get(head, "name", "scenario", str, "a string", Path(file).stem)
    description = ctx.get(head, "description", "scenario", str, "a string", "")
    repetitions = ctx.get(head, "repetitions", "scenario", int, "an integer", 1)
    if repetitions < 1:
        raise ctx.error("scenario.repetitions", f"must be at least 1, got {repetitions}")
    seed = ctx.get(head, "seed", "scenario", int, "an integer", 0)
    if seed < 0:
        raise ctx.error("scenario.seed", f"must be a non-negative integer, got {seed}")
    init = ctx.get(head, "initial_orientation", "scenario", str, "a string", "static")
    if init not in INITIAL_ORIENTATIONS:
        close = P.closest(init, INITIAL_ORIENTATIONS)
        raise ctx.error("scenario.initial_orientation", f"unknown value {init!r}",
                        f"expected one of {', '.join(map(repr, INITIAL_ORIENTATIONS))}"
                        + (f"; did you mean {close[0]!r}?" if close else ""))

    alignment = ctx.get(head, "reference_alignment", "scenario", str, "a string", "none")
    if alignment not in REFERENCE_ALIGNMENTS:
        close = P.closest(alignment, REFERENCE_ALIGNMENTS)
        raise ctx.error("scenario.reference_alignment", f"unknown value {alignment!r}",
                        f"expected one of {', '.join(map(repr, REFERENCE_ALIGNMENTS))}"
                        + (f"; did you mean {close[0]!r}?" if close else ""))

    calibration = ctx.get(head, "segment_calibration", "scenario", str, "a string", "auto")
    if calibration not in SEGMENT_CALIBRATIONS:
        close = P.closest(calibration, SEGMENT_CALIBRATIONS)
        raise ctx.error("scenario.segment_calibration", f"unknown value {calibration!r}",
                        f"expected one of {', '.join(map(repr, SEGMENT_CALIBRATIONS))}"
                        + (f"; did you mean {close[0]!r}?" if close else ""))

    sources = _components(ctx, reg, data, "sources", "source", required=True)
    estimators = _components(ctx, reg, data, "estimators", "estimator", required=True)
    body_model = None
    if "body_model" in data:
        table = ctx.get(data, "body_model", "", dict, "a table [body_model]")
        body_model = _component(ctx, reg, table, "body_model", "body_model")
        if alignment != "none":
            raise ctx.error("scenario.reference_alignment",
                            "reference alignment applies to orientation-only scenarios (no [body_model])",
                            "with a body model, segment_calibration says how the reference is used")
    elif "segment_calibration" in head:
        raise ctx.error("scenario.segment_calibration",
                        "segment calibration applies to scenarios with a [body_model]")

    metrics: tuple[str, ...] = ()
    if "metrics" in data:
        table = ctx.get(data, "metrics", "", dict, "a table [metrics]")
        ctx.check_keys(table, _METRICS_KEYS, "metrics")
        include = ctx.get(table, "include", "metrics", list, "an array of metric names", [])
        known = _known_metrics()
        for i, m in enumerate(include):
            if not isinstance(m, str) or m not in known:
                close = P.closest(str(m), known)
                raise ctx.error(f"metrics.include[{i}]", f"unknown metric {m!r}",
                                f"did you mean {close[0]!r}?" if close else "valid: " + ", ".join(known))
        metrics = tuple(include)

    sweeps = _sweeps(ctx, reg, data, {"sources": sources, "estimators": estimators},
                     body_model=body_model)
    sources = _expand(ctx, reg, sources, [s for s in sweeps if s.target.startswith("sources.")])
    estimators = _expand(ctx, reg, estimators, [s for s in sweeps if s.target.startswith("estimators.")])
    body_sweeps = [s for s in sweeps if s.target == "body_model"]
    if body_sweeps:
        assert body_model is not None  # checked by _sweeps
        variants = _expand(ctx, reg, [body_model], body_sweeps)
        estimators = [replace(e, label=f"{e.label} {v.label[len(body_model.label) + 1:]}", body_model=v,
                              base_label=e.written_label)
                      for e in estimators for v in variants]

    plain = list(estimators)
    constraints, estimators = _constraints(ctx, reg, data, estimators, body_model)

    labels = [e.label for e in estimators]
    baseline = ctx.get(head, "baseline", "scenario", str, "an estimator label", labels[0])
    if baseline not in labels:
        close = P.closest(baseline, labels)
        raise ctx.error("scenario.baseline", f"no estimator is labelled {baseline!r}",
                        f"did you mean {close[0]!r}?" if close else "labels: " + ", ".join(labels))

    paired = ctx.get(head, "paired", "scenario", str, "a string", "estimators")
    if paired not in PAIRINGS:
        raise ctx.error("scenario.paired", f"unknown value {paired!r}",
                        f"expected one of {', '.join(map(repr, PAIRINGS))}")
    source_labels = [s.label for s in sources]
    baseline_source = ctx.get(head, "baseline_source", "scenario", str, "a source label", source_labels[0])
    if baseline_source not in source_labels:
        close = P.closest(baseline_source, source_labels)
        raise ctx.error("scenario.baseline_source", f"no source is labelled {baseline_source!r}",
                        f"did you mean {close[0]!r}?" if close else "labels: " + ", ".join(source_labels))

    tuning = None
    if "tuning" in data:
        from ..analysis.tuning import parse_tuning

        table = ctx.get(data, "tuning", "", dict, "a table [tuning]")
        tuning = parse_tuning(table, estimators=tuple(plain), has_body_model=body_model is not None,
                              registry=reg, file=file)

    return Scenario(
        name=name, description=description, path=None if file.startswith("<") else file,
        repetitions=repetitions, seed=seed, initial_orientation=init, baseline=baseline,
        reference_alignment=alignment, segment_calibration=calibration, paired=paired,
        baseline_source=baseline_source,
        sources=tuple(sources), estimators=tuple(estimators), body_model=body_model,
        metrics=metrics, constraints=tuple(constraints), sweeps=tuple(sweeps), tuning=tuning, raw=dict(data),
    )


def with_data(scenario: Scenario, data: str | Path | Sequence[str | Path], *,
              registry: Registry | None = None) -> Scenario:
    """``scenario`` with every source that reads files (has a ``path`` parameter) reading ``data``.

    ``data`` is one directory or several; several are read together by sources whose
    ``path`` takes a list (``broad``).

    Raises
    ------
    ScenarioError
        No source of the scenario reads files, or several directories were given to a
        source that reads one.
    """
    reg = registry or get_registry()
    dirs = [data] if isinstance(data, (str, Path)) else list(data)
    if not dirs:
        raise ScenarioError("an empty list of data directories was given", where=scenario.path)
    value: str | list[str] = str(dirs[0]) if len(dirs) == 1 else [str(d) for d in dirs]
    sources = []
    for spec in scenario.sources:
        cls = reg.load("source", spec.name)
        if "path" in P.signature_params(cls):  # type: ignore[arg-type]
            if isinstance(value, list):
                try:
                    P.coerce(value, P.type_hints(cls).get("path", P.signature_params(cls)["path"].annotation))
                except P.ParamTypeError:
                    raise ScenarioError(f"{len(dirs)} data directories were given, but source "
                                        f"{spec.label!r} reads one path", where=scenario.path,
                                        hint="give one directory") from None
            spec = replace(spec, params={**spec.params, "path": value})
        sources.append(spec)
    if all(s is t for s, t in zip(sources, scenario.sources, strict=True)):
        raise ScenarioError("a data directory was given (--data, data=), but no source of this scenario "
                            "reads files", where=scenario.path)
    return replace(scenario, sources=tuple(sources))


def _known_metrics() -> list[str]:
    from ..analysis.metrics import METRICS

    return sorted(METRICS)


def _components(ctx: _Ctx, reg: Registry, data: Mapping[str, Any], key: str, kind: Kind,
                *, required: bool) -> list[ComponentSpec]:
    if key not in data:
        if required:
            raise ctx.error(key, f"missing required array of tables [[{key}]]",
                            f"add at least one [[{key}]] with a name")
        return []
    items = data[key]
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise ctx.error(key, f"expected an array of tables [[{key}]], got {_show(items)}")
    if required and not items:
        raise ctx.error(key, "needs at least one entry")
    specs = []
    for i, t in enumerate(items):
        if kind == "estimator" and t.get("name") == "*":
            specs += _every_estimator(ctx, reg, t, f"{key}[{i}]")
        else:
            specs.append(_component(ctx, reg, t, f"{key}[{i}]", kind))
    seen: dict[str, str] = {}
    for s in specs:
        if s.label in seen:
            raise ctx.error(f"{s.key_path}.label", f"label {s.label!r} is already used by {seen[s.label]}",
                            "give each entry a distinct label")
        seen[s.label] = s.key_path
    return specs


def _constraints(ctx: _Ctx, reg: Registry, data: Mapping[str, Any], estimators: list[ComponentSpec],
                 body_model: ComponentSpec | None) -> tuple[list[ComponentSpec], list[ComponentSpec]]:
    """The ``[[constraints]]`` entries as written, and the estimators with their chains.

    Each entry is one method (``name``, ``label``, ``params``); ``after = "<label>"``
    applies it to the output of an earlier entry (a chain; its label defaults to
    ``"<after> + <name>"``); ``estimators = [labels]`` limits it to those estimators
    (default: every one). Every estimator is kept alone, followed by one estimator
    per entry that applies to it, labelled ``"<estimator> + <entry label>"``.
    """
    if "constraints" not in data:
        return [], list(estimators)
    items = data["constraints"]
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise ctx.error("constraints", f"expected an array of tables [[constraints]], got {_show(items)}")
    if items and body_model is None:
        raise ctx.error("constraints", "joint constraints need a [body_model] that declares the joints",
                        'add [body_model] with params = { joints = { elbow = { type = "2dof" } } }')
    declared = _declared_joints(ctx, reg, body_model) if items else ()
    written: list[ComponentSpec] = []
    chains: dict[str, tuple[ComponentSpec, ...]] = {}
    targets: dict[str, tuple[str, ...] | None] = {}
    by_label = {e.label: e for e in estimators}
    written_labels = {e.written_label for e in estimators}
    for i, t in enumerate(items):
        key = f"constraints[{i}]"
        ctx.check_keys(t, _CONSTRAINT_KEYS, key)
        after = ctx.get(t, "after", key, str, "the label of an earlier [[constraints]] entry", None)
        if after is not None and after not in chains:
            close = P.closest(after, list(chains))
            raise ctx.error(f"{key}.after", f"no earlier [[constraints]] entry is labelled {after!r}",
                            f"did you mean {close[0]!r}?" if close else
                            "labels so far: " + (", ".join(chains) or "none"))
        table = {k: v for k, v in t.items() if k in _COMPONENT_KEYS}
        if after is not None and "label" not in table and "name" in table:
            table["label"] = f"{after} + {table['name']}"
        spec = _component(ctx, reg, table, key, "constraint")
        if spec.label in chains:
            raise ctx.error(f"{key}.label", f"label {spec.label!r} is already used by another "
                            "[[constraints]] entry", "give each entry a distinct label")
        _check_joint_types(ctx, reg, spec, declared, key)
        only = ctx.get(t, "estimators", key, list, "an array of estimator labels", None)
        if only is not None:
            for j, label in enumerate(only):
                if label not in by_label and label not in written_labels:
                    close = P.closest(str(label), list(by_label))
                    raise ctx.error(f"{key}.estimators[{j}]", f"no estimator is labelled {label!r}",
                                    f"did you mean {close[0]!r}?" if close else "labels: " + ", ".join(by_label))
            targets[spec.label] = tuple(only)
        else:
            targets[spec.label] = targets.get(after) if after is not None else None
        chains[spec.label] = (*(chains[after] if after is not None else ()), spec)
        written.append(spec)
    out: list[ComponentSpec] = []
    for e in estimators:
        out.append(e)
        for label, chain in chains.items():
            only = targets[label]
            if only is not None and e.label not in only and e.written_label not in only:
                continue
            out.append(replace(e, label=f"{e.label} + {label}", constraints=chain,
                               base_label=f"{e.written_label} + {label}" if e.base_label else ""))
    taken = {e.label for e in estimators}
    for e in out:
        if e.constraints and e.label in taken:
            raise ctx.error("constraints", f"the label {e.label!r} of an estimator with constraints is "
                            "already an estimator's label", "rename the estimator or the constraint")
    return written, out


def _declared_joints(ctx: _Ctx, reg: Registry, body_model: ComponentSpec | None) -> tuple[Any, ...]:
    """The joints the scenario's body model declares (its ``joint_definitions()``)."""
    assert body_model is not None
    cls = reg.load(body_model.kind, body_model.name)  # type: ignore[arg-type]
    model = cls(**dict(body_model.params))
    return tuple(model.joint_definitions())


def _check_joint_types(ctx: _Ctx, reg: Registry, spec: ComponentSpec, declared: tuple[Any, ...],
                       key: str) -> None:
    """Refuse a constraint method for which the body model declares no joint of its types."""
    types = tuple(reg.load("constraint", spec.name).joint_types)
    if any(j.type in types for j in declared):
        return
    joints = ", ".join(f"{j.name} ({j.type})" for j in declared) or "none"
    raise ctx.error(f"{key}.name", f"{spec.name} acts on {' and '.join(types) or 'no'} joints, and the "
                    f"body model declares none of them (joints: {joints})",
                    "declare the joint in [body_model] params, e.g. joints = { elbow = { type = "
                    f"\"{types[0] if types else 'hinge'}\" }} }}")


def _every_estimator(ctx: _Ctx, reg: Registry, table: Mapping[str, Any], key: str) -> list[ComponentSpec]:
    """``name = "*"``: every registered estimator at its defaults; an estimator with a
    ``use_magnetometer`` parameter appears twice, labelled ``"<name> 6D"`` and ``"<name> 9D"``.
    Truth-based pseudo-estimators (``needs_truth``) are left out."""
    ctx.check_keys(table, ("name",), key)
    out = []
    for name in reg.names("estimator"):
        try:
            cls = reg.load("estimator", name)
        except FusionlabError as exc:
            raise ctx.error(f"{key}.name", f"'*' includes {name!r}, which cannot be loaded: {exc.message}",
                            exc.hint) from None
        if getattr(cls, "needs_truth", False):
            continue  # a pseudo-estimator on ground truth (angle-noise) is not an estimator to compare
        if "use_magnetometer" in P.signature_params(cls):
            out.append(ComponentSpec("estimator", name, f"{name} 6D", {"use_magnetometer": False}, key))
            out.append(ComponentSpec("estimator", name, f"{name} 9D", {"use_magnetometer": True}, key))
        else:
            out.append(ComponentSpec("estimator", name, name, {}, key))
    return out


def _component(ctx: _Ctx, reg: Registry, table: Mapping[str, Any], key: str, kind: Kind) -> ComponentSpec:
    ctx.check_keys(table, _COMPONENT_KEYS, key)
    name = ctx.get(table, "name", key, str, "a component name")
    try:
        cls = reg.load(kind, name)
    except FusionlabError as exc:
        raise ctx.error(f"{key}.name", exc.message, exc.hint) from None
    label = ctx.get(table, "label", key, str, "a string", name)
    raw = ctx.get(table, "params", key, dict, "a table of parameters", {})
    params = _check_params(ctx, cls, raw, f"{key}.params", name)
    _instantiate(ctx, cls, params, f"{key}.params")
    return ComponentSpec(kind=kind, name=name, label=label, params=params, key_path=key)


def _check_params(ctx: _Ctx, cls: type, raw: Mapping[str, Any], key: str, name: str) -> dict[str, Any]:
    schema = P.signature_params(cls)
    hints = P.type_hints(cls)
    out: dict[str, Any] = {}
    for pname, value in raw.items():
        if pname not in schema:
            close = P.closest(pname, list(schema))
            hint = (f"did you mean {' or '.join(repr(c) for c in close)}?" if close
                    else "parameters: " + (", ".join(schema) or "none"))
            raise ctx.error(f"{key}.{pname}", f"{name} has no parameter {pname!r}", hint)
        out[pname] = _coerce(ctx, value, hints.get(pname, schema[pname].annotation), f"{key}.{pname}")
    return out


def _coerce(ctx: _Ctx, value: Any, annotation: Any, key: str) -> Any:
    try:
        return P.coerce(value, annotation)
    except P.ParamTypeError as exc:
        raise ctx.error(key, f"expected {exc.expected}, got {_show(value)}") from None


def _instantiate(ctx: _Ctx, cls: type, params: Mapping[str, Any], key: str) -> None:
    try:
        cls(**params)
    except (ParameterError, ValueError, TypeError) as exc:
        message = exc.message if isinstance(exc, FusionlabError) else str(exc)
        raise ctx.error(key, message) from None


def _sweeps(ctx: _Ctx, reg: Registry, data: Mapping[str, Any],
            lists: Mapping[str, list[ComponentSpec]], *, body_model: ComponentSpec | None) -> list[SweepSpec]:
    if "sweeps" not in data:
        return []
    items = data["sweeps"]
    if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
        raise ctx.error("sweeps", f"expected an array of tables [[sweeps]], got {_show(items)}")
    out = []
    for i, t in enumerate(items):
        key = f"sweeps[{i}]"
        ctx.check_keys(t, _SWEEP_KEYS, key)
        target = ctx.get(t, "target", key, str, "'estimators.<label>', 'sources.<label>' or 'body_model'")
        if target == "body_model":
            if body_model is None:
                raise ctx.error(f"{key}.target", "target 'body_model' needs a [body_model] table")
            spec = body_model
        else:
            group, _, label = target.partition(".")
            if group not in lists:
                raise ctx.error(f"{key}.target", f"target {target!r} must start with 'estimators.' or "
                                "'sources.', or be 'body_model'")
            labels = [c.label for c in lists[group]]
            if label not in labels:
                close = P.closest(label, labels)
                raise ctx.error(f"{key}.target", f"no entry in {group} is labelled {label!r}",
                                f"did you mean '{group}.{close[0]}'?" if close else "labels: " + ", ".join(labels))
            spec = next(c for c in lists[group] if c.label == label)
        param = ctx.get(t, "param", key, str, "a parameter name")
        values = ctx.get(t, "values", key, list, "an array of values")
        if not values:
            raise ctx.error(f"{key}.values", "needs at least one value")
        cls = reg.load(spec.kind, spec.name)  # type: ignore[arg-type]
        schema = P.signature_params(cls)
        if param not in schema:
            close = P.closest(param, list(schema))
            raise ctx.error(f"{key}.param", f"{spec.name} has no parameter {param!r}",
                            f"did you mean {close[0]!r}?" if close else "parameters: " + ", ".join(schema))
        annotation = P.type_hints(cls).get(param, schema[param].annotation)
        coerced = [_coerce(ctx, v, annotation, f"{key}.values[{j}]") for j, v in enumerate(values)]
        out.append(SweepSpec(target=target, param=param, values=tuple(coerced), key_path=key))
    return out


def _expand(ctx: _Ctx, reg: Registry, specs: list[ComponentSpec], sweeps: list[SweepSpec]) -> list[ComponentSpec]:
    out: list[ComponentSpec] = []
    for spec in specs:
        mine = [s for s in sweeps if s.target == "body_model" or s.target.split(".", 1)[1] == spec.label]
        if not mine:
            out.append(spec)
            continue
        cls = reg.load(spec.kind, spec.name)  # type: ignore[arg-type]
        for combo in itertools.product(*(s.values for s in mine)):
            params = dict(spec.params)
            tags = []
            for s, v in zip(mine, combo, strict=True):
                params[s.param] = v
                tags.append(f"{s.param}={v}")
            _instantiate(ctx, cls, params, f"{mine[0].key_path}.values")
            out.append(ComponentSpec(kind=spec.kind, name=spec.name, label=f"{spec.label} [{', '.join(tags)}]",
                                     params=params, key_path=spec.key_path,
                                     swept={s.param: v for s, v in zip(mine, combo, strict=True)},
                                     base_label=spec.label))
    return out

"""What a component accepts, described: the schema behind ``fusionlab describe``.

The parameters are those scenario validation checks against
(:func:`fusionlab.scenario.params.signature_params`: the explicit keyword
arguments of the constructor, with their type hints and defaults); this module
adds what the component's numpydoc docstring says about each one. So the names,
types and defaults shown can never drift from what a scenario may set, and a
parameter the docstring forgets shows up as undocumented (the tests require none).

Docstring layout read here (the one fusionlab's components use)::

    Parameters
    ----------
    gyr_noise:
        Gyroscope noise density, rad/s/√Hz (> 0); the orientation-error prior ...
    desk_height, shoulder_height:
        Desk paths only: ...

``name : type`` entries (standard numpydoc) are read too. The class docstring is
read first, then ``__init__``'s, then those of the base classes, so a subclass
that only changes defaults can keep its parent's descriptions.

The unit is taken from the first sentence of the description: a known unit after a
comma (``"Sample rate, Hz"``, ``"lengths, metres; ..."``) or a description that
starts with "Seconds", else a unit suffix of the name (``_deg``, ``_m``, ``_ut``,
``_hz``); none when neither says.
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from . import params as P

#: Spellings of units in descriptions (longest first) -> the unit shown.
_UNITS: tuple[tuple[str, str], ...] = (
    ("rad/s/√Hz", "rad/s/√Hz"), ("°/s/√Hz", "°/s/√Hz"), ("m/s²/√Hz", "m/s²/√Hz"),
    ("(rad/s)²", "(rad/s)²"), ("µT", "µT"), ("uT", "µT"), ("1/s", "1/s"), ("deg/s", "deg/s"), ("°/s", "deg/s"), ("rad/s", "rad/s"),
    ("m/s²", "m/s²"), ("m/s^2", "m/s²"), ("m/s", "m/s"), ("deg²", "deg²"), ("degrees", "deg"),
    ("deg", "deg"), ("°", "deg"), ("radians", "rad"), ("rad", "rad"), ("metres", "m"),
    ("meters", "m"), ("m", "m"), ("seconds", "s"), ("s", "s"), ("Hz", "Hz"), ("bps", "bit/s"),
    ("dimensionless", "1"), ("%", "%"),
)
_UNIT_AFTER_COMMA = re.compile(
    r",\s*(" + "|".join(re.escape(u) for u, _ in _UNITS) + r")(?=$|[\s;:.,)(])")
_NAME_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("baudrate", "bit/s"), ("_deg2", "deg²"), ("_deg", "deg"), ("_ut", "µT"), ("_hz", "Hz"), ("_m", "m"), ("_s", "s"),
)
_ENTRY = re.compile(r"^(?P<names>\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::\s*(?P<type>.*))?$")
_SECTION_RULE = re.compile(r"^-{3,}\s*$")
_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a parameter that has none (the scenario must set it).
REQUIRED: Any = _Required()


@dataclass(frozen=True)
class ParameterDoc:
    """One parameter of a component, as ``fusionlab describe`` shows it.

    Attributes
    ----------
    name:
        The keyword a scenario's ``params`` table uses.
    type:
        What validation accepts, in words (:func:`fusionlab.scenario.params.describe`).
    default:
        The constructor's default, or :data:`REQUIRED`.
    unit:
        The unit, from the description or the name's suffix; empty when neither says.
    summary:
        The first sentence of the description without docstring markup (empty when
        undocumented).
    description:
        The whole description from the docstring, one paragraph.
    """

    name: str
    type: str
    default: Any
    unit: str
    summary: str
    description: str

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def default_text(self) -> str:
        """The default as it would be written in a scenario file (TOML)."""
        return toml_literal(self.default)


def docstring_sections(doc: str | None) -> dict[str, list[str]]:
    """A numpydoc docstring's sections: title -> its lines (dedented), in order."""
    lines = inspect.cleandoc(doc or "").splitlines()
    sections: dict[str, list[str]] = {}
    current: list[str] | None = None
    i = 0
    while i < len(lines):
        if i + 1 < len(lines) and lines[i].strip() and _SECTION_RULE.match(lines[i + 1]) \
                and not lines[i].startswith(" "):
            current = sections.setdefault(lines[i].strip(), [])
            i += 2
            continue
        if current is not None:
            current.append(lines[i])
        i += 1
    return sections


def documented_parameters(cls: type) -> dict[str, str]:
    """Parameter name -> description, from the ``Parameters`` sections of ``cls``.

    Looks at the class docstring, then ``__init__``'s, then the same for each base
    class in method-resolution order; the first description found for a name wins.
    """
    out: dict[str, str] = {}
    for klass in inspect.getmro(cls):
        if klass is object:
            continue
        init = klass.__dict__.get("__init__")
        for doc in (klass.__dict__.get("__doc__"), getattr(init, "__doc__", None)):
            for name, text in _parameters_section(doc).items():
                out.setdefault(name, text)
    return out


def _parameters_section(doc: str | None) -> dict[str, str]:
    lines = docstring_sections(doc).get("Parameters", [])
    out: dict[str, str] = {}
    names: list[str] = []
    body: list[str] = []

    def flush() -> None:
        text = " ".join(" ".join(body).split())
        for n in names:
            out[n] = text

    for line in lines:
        if line and not line[0].isspace():
            match = _ENTRY.match(line.strip())
            if match is None:
                continue
            flush()
            names = [n.strip().lstrip("*") for n in match.group("names").split(",")]
            body = []
        elif names:
            body.append(line.strip())
    flush()
    return out


def first_sentence(text: str) -> str:
    """The text up to the first full stop that ends a sentence (not ``e.g.`` or ``0.5``)."""
    match = re.search(r"(?<!\be\.g)(?<!\bi\.e)(?<!\beq)(?<!\bcf)\.(?=\s+[A-Z`(]|\s*$)", text)
    return text[: match.start() + 1] if match else text


def plain_text(text: str) -> str:
    """Docstring markup removed for a terminal: double backquotes dropped, a role such
    as ``:func:`~fusionlab.analysis.stats.summarize``` reduced to its target (the last part
    with ``~``)."""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), text)
    return text.replace("``", "")


def unit_of(name: str, description: str) -> str:
    """The unit a parameter is in (see the module docstring); empty when unknown."""
    sentence = first_sentence(description)
    match = _UNIT_AFTER_COMMA.search(sentence)
    if match:
        return dict(_UNITS)[match.group(1)]
    if sentence.startswith("Seconds "):
        return "s"
    lowered = name.lower()
    for suffix, unit in _NAME_SUFFIXES:
        if lowered.endswith(suffix):
            return unit
    return ""


def parameter_docs(cls: type) -> tuple[ParameterDoc, ...]:
    """Every parameter a scenario may give ``cls``, in signature order, described."""
    docs = documented_parameters(cls)
    hints = P.type_hints(cls)
    out = []
    for name, p in P.signature_params(cls).items():
        text = docs.get(name, "")
        default = REQUIRED if p.default is inspect.Parameter.empty else p.default
        out.append(ParameterDoc(name=name, type=P.describe(hints.get(name, p.annotation)), default=default,
                                unit=unit_of(name, text), summary=plain_text(first_sentence(text)),
                                description=text))
    return tuple(out)


def toml_literal(value: Any) -> str:
    """``value`` spelt as in a TOML file; ``None`` (leave the key out) as ``(unset)``."""
    if value is REQUIRED:
        return "(required)"
    if value is None:
        return "(unset)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value) or math.isinf(value):
            return str(value).lower()
        return f"{value:.6g}"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{k} = {toml_literal(v)}" for k, v in value.items()) + " }"
    return repr(value)


__all__ = [
    "REQUIRED",
    "ParameterDoc",
    "docstring_sections",
    "documented_parameters",
    "first_sentence",
    "parameter_docs",
    "plain_text",
    "toml_literal",
    "unit_of",
]

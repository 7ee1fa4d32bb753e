"""Check, from a plugin's own tests, that its installed distribution registers its components."""

from __future__ import annotations

import importlib.metadata as md
from collections.abc import Mapping

from ..registry import Kind, build_registry


def check_plugin_registration(distribution: str, components: Mapping[str, type], *,
                              kind: Kind = "estimator") -> None:
    """Assert that installing ``distribution`` registers each ``name -> class`` of ``components``
    through the ``fusionlab.plugins`` entry point, with the distribution's name and version
    as origin.

    Raises ``AssertionError`` naming what is missing — including when the distribution is
    not installed at all (its tests are meant to run against the installed package:
    ``pip install ./plugins/<it>``).
    """
    try:
        version = md.version(distribution)
    except md.PackageNotFoundError:
        raise AssertionError(f"{distribution} is not installed; run `pip install` on its folder first") from None
    registry = build_registry(autoload=True)
    failed = [f for f in registry.failed if f.distribution == distribution]
    assert not failed, f"{distribution} failed to load: {failed[0].error}"
    for name, cls in components.items():
        comp = registry.get(kind, name)
        assert comp.origin.distribution == distribution, (
            f"{kind} {name!r} comes from {comp.origin.distribution}, not {distribution}")
        assert comp.origin.version == version, (
            f"{kind} {name!r} reports version {comp.origin.version}, installed is {version}")
        loaded = comp.load()
        assert loaded is cls, f"{kind} {name!r} loads {loaded!r}, expected {cls!r}"

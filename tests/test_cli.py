"""The command line: one-screen errors without tracebacks, exit codes."""

from __future__ import annotations

import pytest

from fusionlab.cli.main import main


def write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = """
[scenario]
name = "t"
repetitions = 1
[[sources]]
name = "synthetic-arm"
params = { duration = 5.0 }
[[estimators]]
name = "{est}"
{extra}
[body_model]
name = "upper-limb"
"""


@pytest.mark.parametrize(
    ("est", "extra", "key", "hint"),
    [
        ("strapdwn", "", "estimators[0].name", "strapdown"),
        ("strapdown", "params = { integraton = 'exact' }", "estimators[0].params.integraton", "integration"),
        ("strapdown", "params = { integration = 3 }", "estimators[0].params.integration", "one of"),
    ],
)
def test_bad_scenario_exits_2_with_file_key_and_hint(tmp_path, capsys, est, extra, key, hint):
    path = write(tmp_path, BASE.replace("{est}", est).replace("{extra}", extra))
    code = main(["compare", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{path}: {key}" in err.replace("\n", " ")
    assert hint in err
    assert "Traceback" not in err
    assert len(err.splitlines()) <= 6


def test_plugins_lists_builtins_with_origin(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    for name in ("zhou-hu-kf", "strapdown", "ahrs-madgwick", "synthetic-arm", "replay", "upper-limb"):
        assert name in out
    assert "fusionlab 0" in out or "fusionlab" in out


def test_validate_ok(tmp_path, capsys):
    path = write(tmp_path, BASE.replace("{est}", "strapdown").replace("{extra}", ""))
    assert main(["validate", str(path)]) == 0
    assert "ok" in capsys.readouterr().out

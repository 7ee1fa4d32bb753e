"""The README's promises and the documentation site's table of contents."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")

RUN = ("python3 -m venv .venv && . .venv/bin/activate && pip install . && "
       "fusionlab compare scenarios/kf_vs_strapdown.toml")
INSTALL_AND_TEST = 'pip install ".[test]" ./plugins/* && python -m pytest -n auto --dist loadfile'
TEST = "python3 -m venv .venv && . .venv/bin/activate && " + INSTALL_AND_TEST


def test_readme_keeps_the_two_commands_exactly():
    blocks = re.findall(r"```bash\n(.*?)```", README, flags=re.DOTALL)
    lines = [line for b in blocks for line in b.splitlines()]
    assert RUN in lines and TEST in lines


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert INSTALL_AND_TEST in ci


def test_readme_shows_describe_and_the_python_api():
    assert "fusionlab describe zhou-hu-kf" in README
    assert "fusionlab.compare(" in README and ".to_pandas()" in README


def test_the_readme_python_example_runs(capsys):
    pytest.importorskip("pandas")
    code = re.search(r"```python\n(.*?)```", README, flags=re.DOTALL).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102
    df, result = namespace["df"], namespace["result"]
    assert len(df) == len(result.rows()) > 0 and result.scenario.repetitions == 2


def test_every_page_in_the_site_navigation_exists():
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav_yaml = text[text.index("nav:"):text.index("markdown_extensions:")]
    pages = re.findall(r":\s+([\w/.-]+\.md)\s*$", nav_yaml, flags=re.MULTILINE)
    assert "api.md" in pages and "getting-started.md" in pages
    for page in pages:
        assert (ROOT / "docs" / page).is_file(), page


def test_the_docs_extra_has_what_mkdocs_yml_uses():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["optional-dependencies"]
    names = {re.match(r"[\w-]+", r).group(0) for r in extras["docs"]}
    assert {"mkdocs", "mkdocs-material", "mkdocstrings"} <= names

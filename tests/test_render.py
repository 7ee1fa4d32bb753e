"""Terminal tables: numbers are never cut; wide tables are split by columns."""

from __future__ import annotations

import io

from rich.console import Console

from fusionlab.analysis.results import Table
from fusionlab.cli.render import print_tables


def test_wide_table_is_split_and_every_cell_printed():
    columns = tuple(f"estimator-{i:02d}" for i in range(12))
    rows = (("upper_arm", "rms_inclination", "deg", tuple(f"{i}.25±0.{i:02d}" for i in range(12))),
            ("wrist", "rms_position", "m", tuple(f"0.{i:03d}±0.001" for i in range(12))))
    buf = io.StringIO()
    print_tables([Table("t", columns, rows, ("a note",))], Console(file=buf, width=80))
    text = buf.getvalue()
    assert all(len(line) <= 80 for line in text.splitlines())
    for i in range(12):
        assert f"estimator-{i:02d}" in text
        assert f"{i}.25±0.{i:02d}" in text and f"0.{i:03d}±0.001" in text
    assert "(columns 1–" in text
    assert text.count("a note") == 1

"""Table data model and its Markdown, LaTeX and CSV renderings."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from fusionlab.analysis.export import (
    Column,
    DataTable,
    Row,
    latex_escape,
    pairwise_table,
    results_table,
    to_csv,
    to_latex,
    to_markdown,
    write_table,
)
from fusionlab.analysis.stats import bootstrap_mean_ci, pairwise_wilcoxon, summarize
from fusionlab.errors import InputDataError, ParameterError


def small_table() -> DataTable:
    return DataTable(
        index=("estimator",),
        columns=(
            Column("rms_total", "deg", "mean_sd", 2),
            Column("median", "°", "median_iqr", 1),
            Column("p", style="p"),
            Column("n", style="count"),
        ),
        rows=(
            Row(("kf",), ((1.234, 0.456), (1.25, 1.0, 1.5), (0.0321,), (12.0,))),
            Row(("strap_down",), ((10.0, math.nan), None, (0.0004,), (3.0,))),
            Row(("a|b",), ((math.nan, math.nan), (2.0, math.nan, 3.0), (math.nan,), (math.nan,))),
        ),
        title="Errors & 5% tests",
        notes=("mean ± SD over 12 trials", "p < 0.05"),
    )


MARKDOWN = """\
### Errors & 5% tests

| estimator | rms_total (deg) | median (°) | p | n |
|:---|---:|---:|---:|---:|
| kf | 1.23 ± 0.46 | 1.2 [1.0, 1.5] | 0.032 | 12 |
| strap_down | 10.00 | – | <0.001 | 3 |
| a\\|b | n/a | 2.0 | n/a | n/a |

mean ± SD over 12 trials

p < 0.05
"""

LATEX = r"""\begin{table}[htbp]
\centering
\caption{Errors \& 5\% tests}
\label{tab:errors}
\begin{tabular}{lrrrr}
\toprule
estimator & rms\_total (deg) & median ($^\circ$) & p & n \\
\midrule
kf & 1.23 $\pm$ 0.46 & 1.2 [1.0, 1.5] & 0.032 & 12 \\
strap\_down & 10.00 & -- & \textless{}0.001 & 3 \\
a\textbar{}b & n/a & 2.0 & n/a & n/a \\
\bottomrule
\multicolumn{5}{l}{\footnotesize mean $\pm$ SD over 12 trials} \\
\multicolumn{5}{l}{\footnotesize p \textless{} 0.05} \\
\end{tabular}
\end{table}
"""

CSV = """\
estimator,rms_total (deg) mean,rms_total (deg) sd,median (°) median,median (°) q1,median (°) q3,p,n
kf,1.234,0.456,1.25,1.0,1.5,0.0321,12
strap_down,10.0,,,,,0.0004,3
a|b,,,2.0,,3.0,,
"""


def test_markdown_golden():
    assert to_markdown(small_table()) == MARKDOWN


def test_latex_golden():
    assert to_latex(small_table(), label="tab:errors") == LATEX


def test_latex_tabular_only():
    text = to_latex(small_table(), float_env=False)
    assert text.startswith(r"\begin{tabular}{lrrrr}" + "\n" + r"\toprule")
    assert text.endswith(r"\end{tabular}" + "\n")
    assert "caption" not in text and "table}" not in text


def test_csv_golden_and_round_trip():
    t = small_table()
    text = to_csv(t)
    assert text == CSV
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0][0] == "estimator" and len(rows) == 4
    assert all(len(r) == len(rows[0]) for r in rows)
    kf = rows[1]
    assert [float(x) for x in kf[1:7]] == [1.234, 0.456, 1.25, 1.0, 1.5, 0.0321]
    assert int(kf[7]) == 12


def test_csv_round_trips_full_precision_and_awkward_labels():
    x = 1.0 / 3.0
    t = DataTable(("metric", "estimator"), (Column("v", "m/s"),),
                  (Row(('a, "b"', "line\nbreak"), ((x,),)), Row(("c", "d"), ((-1e-300,),))))
    rows = list(csv.reader(io.StringIO(to_csv(t))))
    assert rows[0] == ["metric", "estimator", "v (m/s)"]
    assert rows[1] == ['a, "b"', "line\nbreak", repr(x)]
    assert float(rows[1][2]) == x and float(rows[2][2]) == -1e-300


def test_latex_escapes_special_characters():
    raw = "rms_total 100% & #1 {x} $5 ~ ^ \\ <3 ± 2°"
    esc = latex_escape(raw)
    assert esc == (r"rms\_total 100\% \& \#1 \{x\} \$5 \textasciitilde{} \textasciicircum{} "
                   r"\textbackslash{} \textless{}3 $\pm$ 2$^\circ$")
    t = DataTable(("estimator",), (Column("err_incl", "%", "mean_sd"),),
                  (Row(("my_filter & co",), ((1.0, 0.5),)),), "a_b", ("50% of n_trials",))
    text = to_latex(t)
    body = text.replace(r"\_", "").replace(r"\%", "").replace(r"\&", "")
    assert "_" not in body and "%" not in body
    assert " & " in body  # only the column separators remain
    assert r"my\_filter \& co & 1.00 $\pm$ 0.50 \\" in text
    assert r"\caption{a\_b}" in text


def test_table_rejects_cells_that_do_not_fit():
    with pytest.raises(InputDataError, match="2 numbers"):
        DataTable(("e",), (Column("x", style="mean_sd"),), (Row(("a",), ((1.0,),)),))
    with pytest.raises(InputDataError, match="cells"):
        DataTable(("e",), (Column("x"),), (Row(("a",), ((1.0,), (2.0,))),))
    with pytest.raises(InputDataError, match="labels"):
        DataTable(("e",), (Column("x"),), (Row(("a", "b"), ((1.0,),)),))
    with pytest.raises(InputDataError, match="style"):
        DataTable(("e",), (Column("x", style="mean"),), ())  # type: ignore[arg-type]


VALUES = {
    "kf": {"rms_inclination": [1.0, 2.0, 4.0, 3.0], "rms_heading": [5.0, 6.0, 8.0, 7.0]},
    "strapdown": {"rms_inclination": [10.0, 12.0, np.nan, 11.0]},
}


def test_results_table_mean_sd():
    t = results_table(VALUES, units={"rms_inclination": "deg", "rms_heading": "deg"},
                      title="BROAD", decimals={"rms_heading": 1})
    assert t.index == ("estimator",)
    assert [c.heading for c in t.columns] == ["rms_inclination (deg)", "rms_heading (deg)"]
    s = summarize(VALUES["kf"]["rms_inclination"])
    assert t.rows[0].cells[0] == (s.mean, s.sd)
    assert t.rows[1].cells[1] is None
    md = to_markdown(t)
    assert "| kf | 2.50 ± 1.29 | 6.5 ± 1.3 |" in md
    assert "| strapdown | 11.00 ± 1.00 | – |" in md
    assert "mean ± SD over 3 to 4 trials per cell" in md
    assert "missing (NaN) values left out: strapdown, rms_inclination: 1 of 4" in md


def test_results_table_median_iqr_and_ci():
    t = results_table(VALUES, statistic="median_iqr")
    assert t.rows[0].cells[0] == (2.5, 1.75, 3.25)
    assert "| kf | 2.50 [1.75, 3.25] | 6.50 [5.75, 7.25] |" in to_markdown(t)
    ci = results_table(VALUES, statistic="mean_ci", n_resamples=999, rng=4)
    ref = bootstrap_mean_ci(VALUES["kf"]["rms_heading"], n_resamples=999, rng=4)
    assert ci.rows[0].cells[1] == (6.5, ref.low, ref.high)
    assert ci.notes[0].startswith("mean [95 % CI, BCa bootstrap, 999 resamples]")
    rows = list(csv.reader(io.StringIO(to_csv(ci))))
    assert rows[0][1:4] == [
        "rms_inclination mean", "rms_inclination ci_low", "rms_inclination ci_high"]
    assert float(rows[1][5]) == ref.low
    with pytest.raises(ParameterError):
        results_table(VALUES, statistic="mean")  # type: ignore[arg-type]


def test_pairwise_table():
    rng = np.random.default_rng(2)
    base = rng.uniform(1.0, 2.0, size=8)
    table = {
        "kf": {f"t{i}": v for i, v in enumerate(base)},
        "strapdown": {f"t{i}": v + 3.0 + 0.1 * i for i, v in enumerate(base)},
        "ekf": {f"t{i}": v + rng.normal(0.0, 0.2) for i, v in enumerate(base)},
    }
    res = pairwise_wilcoxon(table, baseline="kf")
    t = pairwise_table(res, unit="deg", title="vs kf")
    assert t.index == ("a", "b")
    assert [c.name for c in t.columns] == ["n", "W", "p", "p adj.", "r", "median Δ"]
    md = to_markdown(t)
    # every difference positive: W = 0, exact p = 2/256, Holm ×2
    assert "| strapdown | kf | 8 | 0.0 | 0.008 | 0.016 | 1.00 | 3.35 |" in md
    assert "p adj.: Holm–Bonferroni over 2 comparisons" in md
    by_metric = pairwise_table({"rms_inclination": res, "rms_heading": res[:1]})
    assert by_metric.index == ("metric", "a", "b")
    assert [r.labels for r in by_metric.rows] == [
        ("rms_inclination", "strapdown", "kf"), ("rms_inclination", "ekf", "kf"),
        ("rms_heading", "strapdown", "kf")]
    assert "rms_heading: Holm–Bonferroni over 1" in to_markdown(by_metric)
    tex = to_latex(t)
    assert r"p adj. & r & median $\Delta$ (deg) \\" in tex
    assert "Δ" not in tex


def test_write_table_by_suffix(tmp_path):
    t = small_table()
    assert write_table(t, tmp_path / "t.md").read_text(encoding="utf-8") == MARKDOWN
    tex = write_table(t, tmp_path / "t.tex", label="tab:errors")
    assert tex.read_text(encoding="utf-8") == LATEX
    assert (write_table(t, tmp_path / "t.csv").read_bytes() == CSV.encode("utf-8"))
    with pytest.raises(ParameterError, match="suffix"):
        write_table(t, tmp_path / "t.xlsx")

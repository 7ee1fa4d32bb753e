"""Analysis: what a comparison computes from the estimates once they exist.

The pipeline's stages (sources, estimators, constraints, kinematics) produce
orientations and joint positions; the modules here turn them into the numbers and
files a paper reports:

* :mod:`~fusionlab.analysis.alignment` — align a reference orientation from another
  frame (a marker cluster, a lab frame) with an estimate;
* :mod:`~fusionlab.analysis.metrics` — errors against ground truth (degrees, metres,
  metres per second), one :class:`~fusionlab.analysis.metrics.MetricValue` each;
* :mod:`~fusionlab.analysis.stats` — summaries and paired tests over trials;
* :mod:`~fusionlab.analysis.results` — run outcomes collected into tidy rows, tables
  and files;
* :mod:`~fusionlab.analysis.export` — tables rendered to Markdown, LaTeX and CSV;
* :mod:`~fusionlab.analysis.traces` — one representative trial re-run with every time
  series kept, for figures;
* :mod:`~fusionlab.analysis.tuning` — parameter tuning with held-out evaluation;
* :mod:`~fusionlab.analysis.report` — one Markdown report over many scenarios.

Nothing is imported here: each module is imported where it is used.
"""

"""Measures, statistics, biological targets, figures and report output.

- :mod:`~neuroant.analysis.measures`   -- maximum distance, area, tortuosity, scans, cue weights,
  per-walk tables, MBON heat maps, homing success rates.
- :mod:`~neuroant.analysis.statistics` -- paired comparisons (t / Wilcoxon), TOST, bootstrap, power
  and sample size (scipy / statsmodels).
- :mod:`~neuroant.analysis.agreement`  -- ring attractor against vector sum: static sweep, step
  agreement along replays, behavioural equivalence (the ring test's analyses).
- :mod:`~neuroant.analysis.targets`    -- the *Melophorus bagoti* targets file.
- :mod:`~neuroant.analysis.figures`    -- paper-style PNG figures, one module per family and one
  style module (imports matplotlib).
- :mod:`~neuroant.analysis.report`     -- atomic text/JSON/CSV writers, a Markdown builder.
- :mod:`~neuroant.analysis.ring_report` -- the ring test's ``report.md``.

Submodules are imported explicitly (``from neuroant.analysis import measures``), so that using
the measures does not import matplotlib.
"""

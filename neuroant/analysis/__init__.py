"""Measures, statistics, biological targets, figures and report output.

- :mod:`~neuroant.analysis.measures`   -- maximum distance, area, tortuosity, scans, cue weights,
  per-walk tables, MBON heat maps, homing success rates.
- :mod:`~neuroant.analysis.statistics` -- paired comparisons (t / Wilcoxon), TOST, bootstrap, power
  and sample size (scipy / statsmodels).
- :mod:`~neuroant.analysis.agreement`  -- two fusions' Learning Vectors compared along a replay.
- :mod:`~neuroant.analysis.targets`    -- the *Melophorus bagoti* targets file.
- :mod:`~neuroant.analysis.figures`    -- paper-style PNG figures, one module per family and one
  style module (imports matplotlib).
- :mod:`~neuroant.analysis.report`     -- atomic text/JSON/CSV writers, a Markdown builder.

Submodules are imported explicitly (``from neuroant.analysis import measures``), so that using
the measures does not import matplotlib.
"""

"""Experiments: each a module of stages, analysis, figures and a report on one runner.

- :mod:`neuroant.experiments.runner`  -- stage store, fingerprints, world/eye factory, progress, outputs.
- :mod:`neuroant.experiments.config`  -- :class:`ExperimentConfig`, presets and overlays (``configs/``).
- :mod:`neuroant.experiments.outputs` -- ``--out`` checks, ``--overwrite``'s layout, the Ctrl-C line.
- :mod:`neuroant.experiments.reproduce` -- the paper's experiments (``neuroant reproduce``).
- :mod:`neuroant.experiments.ringtest` -- vector sum against ring attractor (``neuroant ringtest``);
  its stages in :mod:`neuroant.experiments.ringtest_stages`.
- :mod:`neuroant.experiments.executor` -- where independent work runs: this process, a local process
  pool (``--workers``) or a Dask cluster (``--scheduler``).
- :mod:`neuroant.experiments.parallel` -- stages as a DAG in worker processes; the parent owns the record.
- :mod:`neuroant.experiments.sweep`   -- presets x seeds x config fields as runs, one table (``neuroant sweep``).

**A new experiment** is one module here (its stages as functions of the runner, then analysis,
figures and report) and one TOML in ``configs/``; the CLI registers it as a subcommand. A preset
declares what it runs (``[experiment] stages = [...]``); no code branches on a preset's name.
"""

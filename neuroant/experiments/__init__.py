"""Experiments: each a module of stages, analysis, figures and a report on one runner.

- :mod:`neuroant.experiments.runner`  -- stage store, fingerprints, world/eye factory, progress, outputs.
- :mod:`neuroant.experiments.config`  -- :class:`ExperimentConfig`, presets and overlays (``configs/``).
- :mod:`neuroant.experiments.outputs` -- ``--out`` checks, ``--overwrite``'s layout, the Ctrl-C line.
- :mod:`neuroant.experiments.reproduce` -- the paper's experiments (``neuroant reproduce``).
- :mod:`neuroant.experiments.ringtest` -- vector sum against ring attractor (``neuroant ringtest``).
"""

"""neuroant: the Learning-Vector model of desert-ant learning walks.

Xiang, Sun & Peng (2025): visual (mushroom body), olfactory (lateral horn) and
path-integration (central complex) cues are fused into a Homing Vector, which a
familiarity-driven offset rotates into the Learning Vector that steers the ant.

Sub-packages follow the architecture:

Data flows one way (nothing imports from a layer above it):

- :mod:`neuroant.world`       -- 3D triangle worlds: one loader, the procedural default world.
- :mod:`neuroant.vision`      -- batched panoramic sky-mask renderer, Zernike-moment encoder, and
  :class:`~neuroant.vision.WorldView` (what agents see of a world).
- :mod:`neuroant.brain`       -- mushroom body, lateral horn, central complex, Learning-Vector layer,
  and the cue registry (:mod:`neuroant.brain.cues`).
- :mod:`neuroant.sim`         -- one walk engine (sense, step, driver) with policies for learning
  walks, fitting, homing tests and replays.
- :mod:`neuroant.analysis`    -- measures, statistics, figures and reports.
- :mod:`neuroant.experiments` -- experiments on one runner (``reproduce``, the ring test).
- :mod:`neuroant.config`      -- typed model configuration with the spec's defaults.
- :mod:`neuroant.errors`      -- :class:`~neuroant.errors.NeuroantError`, the base of every error.
"""

__version__ = "0.1.0"

# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Cue weights (the paper's figure 6)
#
# The normalised weights alpha' (odour), beta' (path integration) and gamma' (vision) that the
# Learning-Vector layer gives each cue, within the second walk and across walks: vision gains
# weight as the surroundings become familiar. `NEUROANT_QUICK=1` runs 2 agents x 2 walks.

# %%
import numpy as np

from neuroant.analysis import figures as fig
from neuroant.analysis import measures as ms
from neuroant.notebook import notebook_session
from neuroant.sim.walks import run_learning_walks

nb = notebook_session("04_cue_weights")  # reads NEUROANT_QUICK, NEUROANT_WORLD, NEUROANT_NOTEBOOK_OUT
cfg = nb.config()  # the paper's configuration; when quick, 2 walks, the first a short one
result, _ = run_learning_walks(cfg, nb.eye(cfg), nb.n_agents, seed=0, progress=nb.progress)
rows = ms.walk_table(result.records)

# %% [markdown]
# ## Within walk 2, over normalised steps

# %%
bins = ms.cue_weights_by_bin(result.records[1].weights, result.records[1].active, n_bins=10)
print("mean weights per tenth of LW2 (odour, PI, vision):")
print(np.round(bins.mean_by_bin, 3))
nb.show(fig.plot_cue_weights_within_walk(result.records[1], nb.out / "weights_lw2.png"))

# %% [markdown]
# ## Across walks

# %%
for w in sorted({r["walk"] for r in rows}):
    print(f"LW{w}: " + ", ".join(f"{k} {np.mean(ms.column(rows, k, w)):.3f}" for k in ms.weight_columns(rows)))
nb.show(fig.plot_cue_weights_across_walks(rows, nb.out / "weights_across.png"))

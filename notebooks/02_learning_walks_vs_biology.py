# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Learning walks and their statistics against biology (the paper's figures 2-3)
#
# A population of agents makes its learning walks; maximum distance and area per walk are
# compared with the ranges of *Melophorus bagoti* (Deeti & Cheng 2021, as the paper quotes them;
# the targets file says where each number comes from). `NEUROANT_QUICK=1` runs 2 agents x 2 walks.

# %%
import numpy as np

from neuroant.analysis import figures as fig
from neuroant.analysis import measures as ms
from neuroant.analysis.targets import load_targets
from neuroant.notebook import notebook_session
from neuroant.sim.walks import run_learning_walks

nb = notebook_session("02_learning_walks")  # reads NEUROANT_QUICK, NEUROANT_WORLD, NEUROANT_NOTEBOOK_OUT
cfg = nb.config()  # the paper's configuration; when quick, 2 walks, the first a short one
n_agents = nb.n_agents
eye = nb.eye(cfg)

# %% [markdown]
# ## The walks
# Every agent has its own VPN->KC wiring and random streams (seeded), and its mushroom body
# carries over from walk to walk.

# %%
result, _ = run_learning_walks(cfg, eye, n_agents, seed=0, progress=nb.progress)
rows = ms.walk_table(result.records)
for w in sorted({r["walk"] for r in rows}):
    med = {k: float(np.median(ms.column(rows, k, w))) for k in ("n_steps", "n_scans", "max_distance_m", "area_m2")}
    print(f"LW{w}: " + ", ".join(f"{k} {v:.3g}" for k, v in med.items()))

# %% [markdown]
# ## Figure 2: trajectories, pirouettes marked, and the distance from the nest over the walk

# %%
nb.show(fig.plot_trajectories(result.records, nb.out / "trajectories.png", agents=list(range(min(n_agents, 3)))))
nb.show(fig.plot_distance_over_steps(result.records, nb.out / "distance.png"))

# %% [markdown]
# ## Figure 3: maximum distance and area against the biological ranges

# %%
targets = load_targets()
nb.show(fig.plot_measures_vs_targets(rows, nb.out / "measures_vs_biology.png", targets=targets))
for stat in ("max_distance_m", "area_m2"):
    walks = [w for w in sorted({r["walk"] for r in rows}) if w in targets.walks(stat)]
    inside = targets.fraction_inside(stat, {w: ms.column(rows, stat, w) for w in walks})
    print(stat, "fraction of walks inside mean ± s.d.:", {f"LW{w}": round(v, 2) for w, v in inside.items()})

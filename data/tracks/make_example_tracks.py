"""Write ``example_tracks.csv``: SYNTHETIC learning walks simulated by the model, in the tidy
layout ``neuroant fit --trajectories`` reads (``ant, walk, t, x_m, y_m, event``).

Six agents of the default model on the procedural default world (seed 77), walks 1-4; one point
per step (``t`` = step index), positions rounded to 0.1 mm, ``event = pirouette`` at the scans.

    PYTHONPATH=. python data/tracks/make_example_tracks.py
"""

from __future__ import annotations

import csv
from pathlib import Path

from neuroant.config import ModelConfig
from neuroant.sim.records import STEP_PIROUETTE
from neuroant.sim.walks import run_learning_walks
from neuroant.vision import WorldView
from neuroant.world import default_world

OUT = Path(__file__).resolve().parent / "example_tracks.csv"


def main() -> None:
    res, _ = run_learning_walks(ModelConfig(), WorldView(default_world(), grid_spacing_m=0.02), 6, seed=77)
    with OUT.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["ant", "walk", "t", "x_m", "y_m", "event"])
        for k, rec in enumerate(res.records):
            for b in range(rec.n_agents):
                for t in range(int(rec.n_steps[b]) + 1):
                    x, y = (float(v) for v in rec.xy_m[t, b])
                    event = "pirouette" if int(rec.step_kind[t, b]) == STEP_PIROUETTE else ""
                    w.writerow([f"S{b + 1}", k + 1, t, f"{x:.4f}", f"{y:.4f}", event])
    print(OUT)


if __name__ == "__main__":
    main()

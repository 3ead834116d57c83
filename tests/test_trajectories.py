"""Field trajectories as fitting data (fit/trajectories.py): the measures of a tracked walk are
the model's, the package's own trajectories.csv.gz reads as it is, and bad files are refused
with a message naming the file, line and column."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from fit.trajectories import (
    TrajectoryError,
    read_tracks,
    targets_from_tracks,
    walk_measures,
)
from neuroant.analysis import measures
from neuroant.errors import NeuroantError


def _walk(n: int = 12, scale: float = 1.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = np.cumsum(rng.normal(0, 0.6, n))
    return scale * np.cumsum(0.02 * np.stack([np.cos(a), np.sin(a)], 1), 0)


def _tidy(path, walks: dict, event_at=()):
    lines = ["ant,walk,t,x_m,y_m,event"]
    for (ant, walk), xy in walks.items():
        for t, (x, y) in enumerate(xy):
            lines.append(f"{ant},{walk},{t},{float(x)!r},{float(y)!r},{'pirouette' if t in event_at else ''}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _three_ants(path, **kw):
    return _tidy(path, {(a, w): _walk(10 + 3 * w, seed=10 * i + w) for i, a in enumerate("ABC") for w in (1, 2)}, **kw)


def test_tidy_tracks_give_the_models_measures_and_bootstrap_intervals(tmp_path):
    path = _three_ants(tmp_path / "t.csv", event_at=(2, 5))
    walks = read_tracks(path)
    rows = walk_measures(walks)
    xy = walks[("A", 1)]["xy"]
    r = next(r for r in rows if r["ant"] == "A" and r["walk"] == 1)
    assert r["max_distance_m"] == measures.max_distance_m(xy) and r["area_m2"] == measures.area_m2(xy)
    assert r["n_scans"] == 2 and r["n_steps"] == xy.shape[0] - 1
    targets, _ = targets_from_tracks(path)
    assert targets.statistics == ("max_distance_m", "area_m2", "tortuosity_rad", "n_scans", "n_steps")
    e = targets.entry(2, "max_distance_m")
    v = [r["max_distance_m"] for r in rows if r["walk"] == 2]
    assert e.mean == pytest.approx(np.mean(v)) and e.sd == pytest.approx(np.std(v, ddof=1))
    lo, hi = targets.ci[(2, "max_distance_m")]["mean"]
    assert lo <= e.mean <= hi


def test_the_packages_own_trajectories_csv_gz_reads_as_it_is(tmp_path):
    path = tmp_path / "trajectories.csv.gz"
    head = "preset,agent,walk,t,x_m,y_m,heading_rad,step,r_mbon,alpha_odour,beta_pi,gamma_vision,offset_rad"
    lines = [head]
    for agent in (0, 1):
        for t, (x, y) in enumerate(_walk(8, seed=agent)):
            lines.append(f"default,{agent},1,{t},{x},{y},0.0,{'pirouette' if t == 3 else 'lv'},1.0,0.1,0.8,0.1,0.2")
    with gzip.open(path, "wt") as f:
        f.write("\n".join(lines) + "\n")
    targets, rows = targets_from_tracks(path)
    assert len(rows) == 2 and all(r["n_scans"] == 1 for r in rows)
    assert targets.walks("area_m2") == (1,)


@pytest.mark.parametrize("case, match", [
    ("missing", r"line 1: missing column\(s\) \['y_m'\]"),
    ("text", r"line 3, column 'x_m': 'abc' is not a number"),
    ("nan", r"line 3, column 'y_m': 'nan' is not finite"),
    ("short", r"ant A, walk 1 .*2 point\(s\); a walk needs at least 3"),
    ("cm", r"look like centimetres"),
    ("duplicate", r"line 4, column 't': duplicate \(ant, walk, t\) = \(A, 1, 1\), first on line 3"),
    ("gap", r"column 'walk': walks \[1, 3\] must run 1..K"),
    ("absent", r"not found"),
])  # fmt: skip
def test_bad_tracks_are_refused_naming_file_line_and_column(tmp_path, case, match):
    path = tmp_path / "bad.csv"
    good = ["ant,walk,t,x_m,y_m", "A,1,0,0.0,0.0", "A,1,1,0.01,0.0", "A,1,2,0.02,0.01", "B,1,0,0.0,0.0",
            "B,1,1,0.0,0.01", "B,1,2,0.01,0.02"]  # fmt: skip
    lines = list(good)
    if case == "missing":
        lines = [ln.rsplit(",", 1)[0] for ln in good]
    elif case == "text":
        lines[2] = "A,1,1,abc,0.0"
    elif case == "nan":
        lines[2] = "A,1,1,0.01,nan"
    elif case == "short":
        lines = good[:3] + good[4:]
    elif case == "cm":
        lines = [good[0]] + [f"{a},{w},{t},{float(x) * 100},{float(y) * 100}" for a, w, t, x, y in
                             (ln.split(",") for ln in good[1:])]  # fmt: skip
        lines = [ln.replace(",0.0,", ",0,") for ln in lines]
        lines[2] = "A,1,1,25.0,0.0"
        lines[3] = "A,1,2,50.0,25.0"
    elif case == "duplicate":
        lines[3] = "A,1,1,0.02,0.01"
    elif case == "gap":
        lines = good[:4] + ["A,3,0,0,0", "A,3,1,0.01,0", "A,3,2,0.02,0"] + good[4:]
    if case != "absent":
        path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrajectoryError, match=match) as e:
        targets_from_tracks(path)
    assert isinstance(e.value, NeuroantError) and str(path) in str(e.value)

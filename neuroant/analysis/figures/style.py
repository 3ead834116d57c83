"""The one look of every neuroant figure: fonts, a colour-blind-safe palette, and the figure/save helpers.

Figures draw on their own :class:`matplotlib.figure.Figure` with an Agg canvas (no pyplot, and
no ``matplotlib.use``: a notebook's own backend is left alone), with the rc settings of :data:`STYLE` applied only inside :func:`styled`, and are
saved by :func:`save`: PNG at :data:`DPI` without a timestamp, written atomically, so that the
same data give the same bytes. Categories use the Okabe-Ito colours (distinct under the common
colour-vision deficiencies); continuous maps use viridis / cividis.
"""

from __future__ import annotations

import functools
import io
from pathlib import Path

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from neuroant.analysis.report import atomic_write_bytes

DPI = 150
STYLE = {
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.0,
    "savefig.dpi": DPI,
}

#: Okabe & Ito (2008), "Color Universal Design".
OKABE_ITO = {
    "orange": "#e69f00", "sky_blue": "#56b4e9", "bluish_green": "#009e73", "yellow": "#f0e442",
    "blue": "#0072b2", "vermillion": "#d55e00", "reddish_purple": "#cc79a7", "black": "#000000",
}  # fmt: skip
#: One colour per learning walk (vermillion late: it marks pirouettes; yellow last: faint on white).
WALK_COLORS = tuple(OKABE_ITO[k] for k in ("blue", "bluish_green", "orange", "reddish_purple", "sky_blue",
                                           "vermillion", "black", "yellow"))
#: Two groups compared (e.g. normal against reduced vision).
GROUP_COLORS = (OKABE_ITO["blue"], OKABE_ITO["vermillion"])
#: The ring test's two fusions.
FUSION_COLORS = {"vector": OKABE_ITO["blue"], "ring": OKABE_ITO["vermillion"]}
#: Outcomes: success / equivalent against failure / not shown equivalent.
GOOD, BAD = OKABE_ITO["bluish_green"], OKABE_ITO["vermillion"]
NEUTRAL = "0.55"
#: Continuous maps (MBON novelty) and rates in [0, 1] (homing success).
MAP_CMAP = "viridis"
RATE_CMAP = "cividis"
#: Ordered categories drawn from a map (weight ratios, walks in a cumulative plot).
ORDERED_CMAP = "viridis"

# The cues' labels and colours are the cue registry's (neuroant.brain.cues).


def styled(fn):
    """Run ``fn`` with :data:`STYLE` applied (only for its duration)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def figure(width_in: float, height_in: float) -> Figure:
    """A constrained-layout figure on its own Agg canvas."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG (no ``Software`` metadata: byte-identical reruns), atomically; returns the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    fig.clear()  # the figure is not reused: free its artists now
    return atomic_write_bytes(path, buf.getvalue())


def walk_color(i: int) -> str:
    return WALK_COLORS[i % len(WALK_COLORS)]


def walk_label(labels, i: int) -> str:
    return labels[i] if labels is not None else f"LW{i + 1}"


def colormap(name: str):
    return matplotlib.colormaps[name]

"""Agreement of two fusions' Learning Vectors along teacher-forced replays of the same walks.

A :class:`neuroant.sim.replay.StepReplay` holds, per step, the Learning-Vector angle each fusion
gives for the same inputs; these are the per-step measures the ring test summarises and plots.
"""

from __future__ import annotations

import torch

from neuroant.brain.central_complex import wrap_angle
from neuroant.sim.replay import StepReplay


def _unit(angle: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)


def step_disagreement_deg(replay: StepReplay) -> torch.Tensor:
    """``(T, B)`` |angle between the ring's and the vector sum's Learning Vectors| (deg); NaN off LV steps."""
    d = wrap_angle(replay.theta_lv_rad["ring"] - replay.theta_lv_rad["vector"]).abs()
    return torch.where(replay.lv_step, torch.rad2deg(d), torch.full_like(d, float("nan")))


def resultant_ratio(replay: StepReplay) -> torch.Tensor:
    """``(T, B)`` |H| / sum of the weights of the vector sum: 1 = cues aligned, 0 = they cancel."""
    h = (replay.weights[..., None] * _unit(replay.cue_angles_rad)).sum(-2)
    total = replay.weights.sum(-1)
    return torch.where(total > 0, h.norm(dim=-1) / torch.where(total > 0, total, torch.ones_like(total)),
                       torch.full_like(total, float("nan")))

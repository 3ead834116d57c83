"""Save and load a trained population of agents as plain data (no pickle, nothing runs on load).

An agent file is two files side by side:

- ``<name>.safetensors``: the tensors, in the `safetensors <https://huggingface.co/docs/safetensors>`_
  format: the mushroom body's wiring and weights (``mb.vpn2kc_pre``, ``mb.vpn2kc_post``,
  ``mb.w_vpn2kc``, ``mb.w_kc2mbon``, each ``(A, ...)`` for ``A`` agents, as
  :meth:`~neuroant.brain.MushroomBody.snapshot` holds them) and the agents' random ``keys`` ``(A,)``;
- ``<name>.json``: the sidecar: ``format`` (``"neuroant-agent"``), ``format_version``, the
  ``sha256`` of the tensor file, the mushroom body's config and surrogate, the whole model config
  (:meth:`~neuroant.config.ModelConfig.to_dict`), the ``seed``, the ``neuroant_version`` and any
  ``extra`` the caller adds (preset, walks learned, the run's fingerprint, ...).

:func:`load_agent` recomputes the tensor file's SHA-256 and refuses a file that differs from the
sidecar's (:class:`AgentError`), so an altered or swapped weight file is never used silently.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from neuroant import __version__
from neuroant.errors import NeuroantError
from neuroant.integrity import read_verified

FORMAT = "neuroant-agent"
FORMAT_VERSION = 1
_MB_PREFIX = "mb."


class AgentError(NeuroantError, ValueError):
    """An agent file is missing, altered (hash mismatch) or malformed; the message names the file."""


@dataclass
class SavedAgent:
    """What :func:`load_agent` returns: a population of ``mb.n_agents`` trained agents.

    ``config`` is the :class:`~neuroant.config.ModelConfig` they were trained with, ``keys`` their
    ``(A,)`` random keys (continue their walks with ``run_learning_walks(..., brain=..., keys=keys)``),
    ``extra`` the caller's metadata.
    """

    mb: Any
    config: Any
    seed: int
    keys: torch.Tensor
    extra: dict = field(default_factory=dict)


def sidecar_path(path: str | Path) -> Path:
    """The JSON sidecar of an agent tensor file: ``x.safetensors`` -> ``x.json``."""
    return Path(path).with_suffix(".json")


def save_agent(path: str | Path, mb, config, seed: int, keys: torch.Tensor, extra: dict | None = None) -> Path:
    """Write ``mb`` (a :class:`~neuroant.brain.MushroomBody` or its ``snapshot()``) and its metadata.

    Args:
        path: the tensor file (``.safetensors``); the sidecar is :func:`sidecar_path`.
        config: the :class:`~neuroant.config.ModelConfig` (or its ``to_dict()``).
        seed: the seed the population was built from.
        keys: ``(A,)`` the agents' random keys.
        extra: JSON-able metadata (preset, walks learned, run fingerprint, ...).

    Returns the tensor file's path. Both files are written atomically.
    """
    from safetensors.torch import save as st_save

    from neuroant.analysis.report import atomic_write_bytes, atomic_write_json

    snap = mb if isinstance(mb, dict) else mb.snapshot()
    cfg = config if isinstance(config, dict) else config.to_dict()
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise AgentError(f"seed: expected an int, got {seed!r}")
    # safetensors wants contiguous tensors that share no memory: clone each one
    tensors = {f"{_MB_PREFIX}{k}": v.detach().cpu().contiguous().clone() for k, v in snap["state"].items()}
    tensors["keys"] = torch.as_tensor(keys).detach().cpu().contiguous().clone()
    n_agents = int(next(iter(snap["state"].values())).shape[0])
    if tensors["keys"].shape != (n_agents,):
        raise AgentError(f"keys: expected shape ({n_agents},) for {n_agents} agents, got {tuple(tensors['keys'].shape)}")
    data = st_save(tensors, metadata={"format": FORMAT, "format_version": str(FORMAT_VERSION)})
    p = Path(path)
    atomic_write_bytes(p, data)
    atomic_write_json(sidecar_path(p), {
        "format": FORMAT, "format_version": FORMAT_VERSION, "tensor_file": p.name,
        "sha256": hashlib.sha256(data).hexdigest(), "n_agents": n_agents,
        "mushroom_body": {"config": snap["config"], "surrogate": snap["surrogate"]},
        "model_config": cfg, "seed": seed, "neuroant_version": __version__, "extra": extra or {},
    })
    return p


def _sidecar(path: Path) -> dict:
    side = sidecar_path(path)
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except OSError as e:
        raise AgentError(f"{side}: cannot read the agent's sidecar ({e})") from e
    except ValueError as e:
        raise AgentError(f"{side}: not JSON ({e})") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise AgentError(f"{side}: not a {FORMAT} sidecar (format {meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("format_version") != FORMAT_VERSION:
        raise AgentError(f"{side}: format_version {meta.get('format_version')!r}; this neuroant reads {FORMAT_VERSION}")
    for k in ("sha256", "mushroom_body", "model_config", "seed"):
        if k not in meta:
            raise AgentError(f"{side}: missing {k!r}")
    return meta


def load_agent(path: str | Path) -> SavedAgent:
    """Read an agent file written by :func:`save_agent`; refuses a tensor file whose hash differs.

    Raises :class:`AgentError` (a :class:`~neuroant.errors.NeuroantError`) naming the file.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load as st_load

    from neuroant.brain import MushroomBody
    from neuroant.config import ModelConfig

    p = Path(path)
    meta = _sidecar(p)
    data = read_verified(p, meta["sha256"], AgentError, "the agent's tensors", sidecar_path(p).name)
    try:
        tensors = st_load(data)
    except (SafetensorError, ValueError) as e:
        raise AgentError(f"{p}: not a safetensors file ({e})") from e
    state = {k[len(_MB_PREFIX):]: v for k, v in tensors.items() if k.startswith(_MB_PREFIX)}
    if "keys" not in tensors:
        raise AgentError(f"{p}: no 'keys' tensor")
    mbm = meta["mushroom_body"]
    try:
        mb = MushroomBody.from_snapshot({"config": mbm["config"], "surrogate": mbm["surrogate"], "state": state})
        config = ModelConfig.from_dict(meta["model_config"])
    except NeuroantError as e:
        raise AgentError(f"{p}: {e}") from e
    return SavedAgent(mb=mb, config=config, seed=int(meta["seed"]), keys=tensors["keys"], extra=meta.get("extra", {}))

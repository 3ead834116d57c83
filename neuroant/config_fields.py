"""Config field metadata and its checks: :func:`config_field`, :func:`validate`, :func:`section_from_dict`.

The machinery under every typed config dataclass (the model's sections, :mod:`neuroant.config` and
:mod:`neuroant.config_protocol`; the experiment's, :mod:`neuroant.experiments.config`), kept apart
from the sections so that those read as the model's parameters, and so that every section module
can build on it without importing another. A field's metadata holds a one-line ``doc``, optional
``min``/``max`` bounds (the size bounds ``MAX_*`` are here: one machine's limits, shared by the
sections), ``choices``, for lists ``max_len``/``length`` and a ``check`` of its own;
:func:`validate` enforces them and raises :class:`ConfigError` naming the dotted field path
(``walks.p_random``). Some list rules go by field name (the ``_*_LISTS`` sets: every field so
named, in any section). A section's rules across its fields are its own ``cross_check(prefix)``
method, which :func:`validate` calls after the fields pass.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable
from dataclasses import field
from typing import Any

from neuroant.config_io import ConfigError

# Upper bounds of the size-like fields, for a 24 GiB machine (the reason beside each: what the
# largest value allocates, per agent unless said). A bound is a guard against a typo (1e9 for
# 1e3), not a tuning: each lies 10-100x beyond any run of the paper's.
#: KCs: the reference wiring draws ``(n_vpn, n_kc + 1)`` float32 uniforms per agent (81 x 1e5 x 4 B
#: = 32 MB) and every view's KC activity is ``n_kc`` wide; 25x the paper's 4,000, 2.5x the compass's 40,000.
MAX_KC = 100_000
#: VPN x KC entries of one agent's wiring draw (float32): 2**28 = 1 GiB, so ten agents fit in memory.
MAX_WIRING_ENTRIES = 1 << 28
#: Probe directions (odour, visual): each is a render or a field sample per agent and step; 0.1 deg apart.
MAX_PROBES = 3_600
#: Steps of one walk or homing run: the engine records ``(T, B, ...)`` float64 per step; the homing
#: test's 2,560 walkers x 10,000 steps x ~100 B of records ~ 2.6 GB.
MAX_STEPS = 10_000
#: A release list's length: releases = distances x directions, each a walker per agent and stage.
MAX_RELEASE_LIST = 32


def check_wiring_size(path: str, n_in: int, n_kc: int) -> None:
    """One agent's wiring draw holds ``n_in x n_kc`` float32 uniforms: at most :data:`MAX_WIRING_ENTRIES`."""
    if n_in * n_kc > MAX_WIRING_ENTRIES:
        raise ConfigError(
            f"{path}: {n_in} inputs x {n_kc} KCs = {n_in * n_kc:,} wiring entries per agent exceed "
            f"{MAX_WIRING_ENTRIES:,} (1 GiB of float32 per agent)"
        )


def config_field(
    default,
    doc: str,
    *,
    min=None,
    max=None,
    choices=None,
    min_exclusive=False,
    allow_empty=False,
    max_len=None,
    length=None,
    check: Callable[[list, str], None] | None = None,
):
    """A dataclass field with validation metadata (``choices``, ``min`` and ``max`` of a list field
    apply to each item; ``max_len``/``length`` to its length; ``check(value, path)``, if given, checks a list
    field in place of those rules)."""
    meta = {
        "doc": doc,
        "min": min,
        "max": max,
        "choices": choices,
        "min_exclusive": min_exclusive,
        "allow_empty": allow_empty,
        "max_len": max_len,
        "length": length,
        "check": check,
    }
    if isinstance(default, (list, tuple, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


#: Lists of counts: their entries must be integers (a float would be truncated where used).
_INTEGER_LISTS = {"rotate_after_walks", "compass_view"}
_PROBABILITY_LISTS = {"p_random", "homing_fraction"}
_POSITIVE_LISTS = {
    "max_distance_m",
    "sigma_m",
    "planned_factor",
    "scan_factor",
    "mean_scans",
    "distances_m",
    "rotate_after_walks",
    "probe_distances_m",
}
_NONNEGATIVE_LISTS = {"kappa"}
#: Lists of names, checked for their shape only (the layer that uses them resolves them).
_NAME_LISTS = {"fitted": "fittable constant", "cues": "cue"}


def _check_scalar(path: str, value: Any, meta: dict) -> None:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if isinstance(value, float) and not math.isfinite(value):  # an int is finite (and may exceed a float)
            raise ConfigError(f"{path} = {value!r} is not finite")
        lo, hi = meta.get("min"), meta.get("max")
        if lo is not None and (value < lo or (meta.get("min_exclusive") and value == lo)):
            op = ">" if meta.get("min_exclusive") else ">="
            raise ConfigError(f"{path} = {value!r} must be {op} {lo}")
        if hi is not None and value > hi:
            raise ConfigError(f"{path} = {value!r} must be <= {hi}")
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{path} = {value!r} must be one of {list(choices)}")


def _check_names(path: str, names: list, what: str, allow_empty: bool) -> None:
    """A list of distinct identifiers; what they name is resolved where they are used."""
    if not names and not allow_empty:
        raise ConfigError(f"{path} must not be empty (at least one {what})")
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n.isidentifier():
            raise ConfigError(f"{path}[{i}] = {n!r} must be a {what} name (an identifier)")
    if len(set(names)) != len(names):
        raise ConfigError(f"{path} = {names!r} repeats a name")


def _check_list(path: str, name: str, value: list, meta: dict) -> None:
    if name in _NAME_LISTS:
        _check_names(path, value, _NAME_LISTS[name], bool(meta.get("allow_empty")))
        return
    check = meta.get("check")
    if check is not None:
        check(value, path)
        return
    if not value and not meta.get("allow_empty"):
        raise ConfigError(f"{path} must not be empty")
    length, max_len = meta.get("length"), meta.get("max_len")
    if length is not None and len(value) != length:
        raise ConfigError(f"{path} = {value!r} must have {length} entries")
    if max_len is not None and len(value) > max_len:
        raise ConfigError(f"{path} has {len(value)} entries; at most {max_len}")
    choices = meta.get("choices")
    if choices is not None:  # a list of names (e.g. experiment.stages)
        for i, v in enumerate(value):
            if v not in choices:
                raise ConfigError(f"{path}[{i}] = {v!r} must be one of {list(choices)}")
        return
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"{path}[{i}] = {v!r} must be a finite number")
        if name in _INTEGER_LISTS and not isinstance(v, int):
            raise ConfigError(f"{path}[{i}] = {v!r} must be an integer")
        if name in _PROBABILITY_LISTS and not 0.0 <= v <= 1.0:
            raise ConfigError(f"{path}[{i}] = {v!r} is a probability and must lie in [0, 1]")
        if name in _POSITIVE_LISTS and v <= 0:
            raise ConfigError(f"{path}[{i}] = {v!r} must be > 0")
        if name in _NONNEGATIVE_LISTS and v < 0:
            raise ConfigError(f"{path}[{i}] = {v!r} must be >= 0")
        _check_scalar(f"{path}[{i}]", v, {"min": meta.get("min"), "max": meta.get("max")})


def _check_table(path: str, value: dict) -> None:
    """``cue_settings``: a table of tables (one per cue name); the cue checks its own keys."""
    for name, settings in value.items():
        if not isinstance(name, str) or not name.isidentifier():
            raise ConfigError(f"{path}: {name!r} must be a cue name (an identifier)")
        if not isinstance(settings, dict):
            raise ConfigError(f"{path}.{name} must be a table of the cue's settings, got {type(settings).__name__}")


def validate(cfg: Any, prefix: str = "") -> None:
    """Check every field of a config dataclass (recursively), then its ``cross_check``; raise :class:`ConfigError`."""
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            validate(value, path + ".")
        elif isinstance(value, list):
            _check_list(path, f.name, value, dict(f.metadata))
        elif isinstance(value, dict):
            _check_table(path, value)
        else:
            _check_scalar(path, value, dict(f.metadata))
    cross_check = getattr(cfg, "cross_check", None)
    if cross_check is not None:
        cross_check(prefix)


def _coerce(path: str, value: Any, default: Any) -> Any:
    """Accept ints for floats (TOML writes 1 for 1.0); reject anything else of the wrong type."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{path} = {value!r} must be true or false")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path} = {value!r} must be a number")
        try:
            return float(value)
        except OverflowError:  # an int beyond float range (e.g. 10**400)
            raise ConfigError(f"{path} = {value!r} is out of range") from None
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path} = {value!r} must be an integer")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{path} = {value!r} must be a string")
        return value
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path} = {value!r} must be a list")
        return list(value)
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise ConfigError(f"{path} = {value!r} must be a table")
        return {k: dict(v) if isinstance(v, dict) else v for k, v in value.items()}
    return value


def section_from_dict(cls, data: dict[str, Any], prefix: str, *, self_validating: bool = False):
    """An instance of the config dataclass ``cls`` from ``data``, checked; errors name ``prefix`` + field.

    ``self_validating``: ``cls`` validates itself on construction (``ModelConfig.__post_init__``), so
    it is not checked twice; its sections are checked as they are built."""
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'} must be a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known), key=str)
    if unknown:
        raise ConfigError(f"unknown config key {prefix}{unknown[0]} (known: {', '.join(known)})")
    kwargs = {}
    for name, f in known.items():
        if name not in data:
            continue
        sub = hints[name]
        if dataclasses.is_dataclass(sub):
            kwargs[name] = section_from_dict(sub, data[name], f"{prefix}{name}.")
        else:
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:  # a required field: no default to coerce towards
                raise TypeError(f"{prefix}{name}: a config field without a default")
            kwargs[name] = _coerce(prefix + name, data[name], default)
    obj = cls(**kwargs)
    if not self_validating:
        validate(obj, prefix)
    return obj

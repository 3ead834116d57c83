"""The one runner every experiment uses: stages, fingerprints, worlds and eyes, progress, outputs.

- :class:`StageStore`: each finished stage is plain data (nested dicts/lists/tuples of tensors,
  numbers, strings and None) saved with ``torch.save`` to ``OUT/stages/<name>.pt`` atomically and
  recorded in ``OUT/state.json`` with its SHA-256. Loading checks the hash and then uses
  ``torch.load(weights_only=True)``, so a swapped, truncated or hostile file raises
  :class:`StageError` naming it and never runs code.
- :func:`fingerprint`: a digest of every input (configs, seed, agents, world files, version);
  ``--resume`` with other inputs is refused with a message naming the settings that differ.
- :class:`Runner`: owns the store, a cached world/eye factory (``eye_factory`` hook), progress
  bars, per-stage wall times (kept in ``state.json`` across resumes) and atomic writers; it
  checks ``--out`` first (:mod:`.outputs`: refuse a non-empty folder without ``--resume`` or
  ``--overwrite``), and as a context manager turns a Ctrl-C into :class:`RunInterrupted` saying
  what finished, and removes the folder a failed start created.

- :meth:`Runner.run_stages`: stages declare the stages they need (a small DAG,
  :class:`~neuroant.experiments.parallel.Stage`); with ``workers > 1`` independent stages run in
  worker processes (:mod:`.executor`, :mod:`.parallel`) and this process alone writes the store.

An interrupted run resumed gives the same result as an uninterrupted one because every stage is
a pure function of the fingerprinted inputs and of earlier stages, which are reloaded from disk.
"""

from __future__ import annotations

import hashlib
import io
import json
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from neuroant import __version__
from neuroant.analysis.report import (
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    write_csv,
)
from neuroant.errors import NeuroantError
from neuroant.experiments.outputs import (
    RunInterrupted,
    check_out_dir,
    clear_outputs,
    remove_if_empty,
)
from neuroant.integrity import read_verified, sha256_file

if TYPE_CHECKING:
    from neuroant.experiments.parallel import Stage

__all__ = [
    "ResumeError",
    "RunInterrupted",
    "Runner",
    "StageError",
    "StageStore",
    "WorldsAndEyes",
    "check_plain",
    "fingerprint",
    "flatten",
    "load_stage",
    "sha256_file",
    "stage_bytes",
    "world_identity",
]


class StageError(NeuroantError, ValueError):
    """A stage file is missing from the record, altered, corrupt or not plain data (names the file)."""


class ResumeError(NeuroantError, ValueError):
    """``--resume`` on an output directory that holds a run with other inputs (names the settings)."""


# --------------------------------------------------------------------------------------------
# Plain data, hashes and fingerprints
# --------------------------------------------------------------------------------------------

_SCALARS = (bool, int, float, str, type(None))


def check_plain(obj: Any, where: str) -> None:
    """Raise :class:`StageError` unless ``obj`` is plain data (what ``weights_only`` loads).

    Plain: tensors, bool/int/float/str/None, and lists, tuples and dicts (str or int keys) of them.
    """
    if isinstance(obj, (torch.Tensor, *_SCALARS)):
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not isinstance(k, str | int) or isinstance(k, bool):
                raise StageError(f"{where}: key {k!r} is not a str or int")
            check_plain(v, f"{where}[{k!r}]")
        return
    if isinstance(obj, list | tuple) and type(obj) in (list, tuple):  # not a NamedTuple
        for i, v in enumerate(obj):
            check_plain(v, f"{where}[{i}]")
        return
    raise StageError(f"{where}: {type(obj).__name__} is not plain data (tensors, numbers, strings, dicts, lists); "
                     "convert it (e.g. dataclasses.asdict, torch.from_numpy) before saving")


def world_identity(name: str) -> dict[str, Any]:
    """What a world name means, for a fingerprint: the name and, for a file, its SHA-256."""
    p = Path(name)
    return {"name": name, "sha256": sha256_file(p) if name not in ("default", "empty") and p.is_file() else None}


def flatten(d: Mapping, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``; lists stay values."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def fingerprint(settings: Mapping) -> str:
    """16 hex digits of the SHA-256 of ``settings`` (JSON with sorted keys)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


_digest = fingerprint  # StageStore's argument of that name shadows the function


def _differences(old: Mapping, new: Mapping, most: int = 3) -> str:
    a, b = flatten(json.loads(json.dumps(old, default=str))), flatten(json.loads(json.dumps(new, default=str)))
    keys = [k for k in sorted(set(a) | set(b)) if a.get(k, "<unset>") != b.get(k, "<unset>")]
    parts = [f"{k}: {a.get(k, '<unset>')!r} then, {b.get(k, '<unset>')!r} now" for k in keys[:most]]
    more = f" and {len(keys) - most} more" if len(keys) > most else ""
    return "; ".join(parts) + more


def stage_bytes(name: str, payload: Any) -> bytes:
    """The bytes of stage ``name``'s file: ``payload`` checked as plain data, then ``torch.save``."""
    check_plain(payload, f"stage {name!r}")
    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def load_stage(stage_dir: Path, done: Mapping[str, Mapping[str, Any]], name: str, recorded_in: str) -> Any:
    """Stage ``name``'s payload from ``stage_dir``, checked against its record in ``done``
    (``file``, ``sha256``); :class:`StageError` naming the file if it is not the one recorded."""
    if name not in done:
        raise StageError(f"stage {name!r} has not finished (finished: {', '.join(done) or 'none'})")
    entry = done[name]
    path = Path(stage_dir) / entry["file"]
    data = read_verified(path, entry["sha256"], StageError, f"stage {name!r}", recorded_in)
    try:  # weights_only: the unpickler builds only tensors and plain containers, never calls code
        payload = torch.load(io.BytesIO(data), weights_only=True)
    except Exception as e:  # whatever a foreign file makes the unpickler raise, the answer is the same
        raise StageError(f"{path}: not a plain-data stage file (corrupt, truncated or foreign): {e}") from e
    check_plain(payload, str(path))
    return payload


# --------------------------------------------------------------------------------------------
# The stage store
# --------------------------------------------------------------------------------------------


class StageStore:
    """Finished stages of one run under ``out_dir/stages``, recorded in ``out_dir/state.json``.

    Args:
        out_dir: the run's output directory.
        fingerprint: the run's inputs: a mapping of settings (then a refused resume names the
            settings that differ) or an opaque digest string.
        resume: keep the stages a previous run with the same fingerprint finished; otherwise start
            afresh (the record is reset).
    """

    def __init__(self, out_dir: str | Path, fingerprint: str | Mapping, resume: bool):
        out_dir = Path(out_dir)
        self.dir = out_dir / "stages"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.state_path = out_dir / "state.json"
        if isinstance(fingerprint, Mapping):
            self.settings: dict | None = json.loads(json.dumps(fingerprint, default=str))
            self.fingerprint = _digest(self.settings)
        else:
            self.settings, self.fingerprint = None, str(fingerprint)
        self.done: dict[str, dict[str, Any]] = {}
        self.outputs: list[str] = []  # files written besides the stages (what --overwrite removes)
        if resume and self.state_path.exists():
            self.done = self._resumable(out_dir)
        self._write_state()

    def _resumable(self, out_dir: Path) -> dict[str, dict[str, str]]:
        try:
            state = json.loads(self.state_path.read_text())
        except (OSError, ValueError) as e:
            raise StageError(f"{self.state_path}: not a readable run record ({e})") from e
        if not isinstance(state, dict):
            raise StageError(f"{self.state_path}: not a run record (a JSON {type(state).__name__}, not an object)")
        if state.get("fingerprint") != self.fingerprint:
            old = state.get("settings")
            why = f" ({_differences(old, self.settings)})" if isinstance(old, dict) and self.settings else ""
            raise ResumeError(f"{out_dir} holds a run with other settings{why}; "
                              "use another --out or run without --resume")
        done = {}
        old_outputs = state.get("outputs", [])
        self.outputs = [o for o in old_outputs if isinstance(o, str)] if isinstance(old_outputs, list) else []
        for name, entry in state.get("done", {}).items():
            if not (isinstance(entry, dict) and isinstance(entry.get("file"), str) and isinstance(entry.get("sha256"), str)):
                raise StageError(f"{self.state_path}: the record of stage {name!r} has no file and sha256")
            if (self.dir / entry["file"]).exists():  # a deleted file: that stage runs again
                done[name] = entry
        return done

    def _write_state(self) -> None:
        state = {"fingerprint": self.fingerprint, "done": self.done, "outputs": self.outputs, "version": __version__}
        if self.settings is not None:
            state["settings"] = self.settings
        atomic_write_json(self.state_path, state)

    def has(self, name: str) -> bool:
        return name in self.done

    def names(self) -> list[str]:
        """Finished stages in the order they finished."""
        return list(self.done)

    def load(self, name: str) -> Any:
        """Stage ``name``'s payload; :class:`StageError` naming the file if it is not the one recorded."""
        return load_stage(self.dir, self.done, name, str(self.state_path))

    def wall_s(self) -> dict[str, float]:
        """Compute time of each finished stage, whichever run computed it."""
        return {n: float(e["wall_s"]) for n, e in self.done.items() if isinstance(e.get("wall_s"), int | float)}

    def record_output(self, rel: str | Path) -> None:
        """Note a file written in the run folder (relative path), so ``--overwrite`` removes it."""
        rel = Path(rel).as_posix()
        if rel not in self.outputs:
            self.outputs.append(rel)
            self._write_state()

    def save(self, name: str, payload: Any, wall_s: float | None = None) -> None:
        """Save ``payload`` (plain data, checked) as stage ``name`` atomically, then record it
        (with ``wall_s``, its compute time, if given)."""
        self.save_bytes(name, stage_bytes(name, payload), wall_s)

    def save_bytes(self, name: str, data: bytes, wall_s: float | None = None) -> None:
        """Save stage ``name`` from its file's bytes (:func:`stage_bytes`, e.g. made by a worker
        process) atomically, then record it with its SHA-256 (and ``wall_s``)."""
        fname = f"{name}.pt"
        atomic_write_bytes(self.dir / fname, data)
        self.done[name] = {"file": fname, "sha256": hashlib.sha256(data).hexdigest()}
        if wall_s is not None:
            self.done[name]["wall_s"] = float(wall_s)
        self._write_state()

    def run(self, name: str, fn: Callable[[], Any]) -> Any:
        """Stage ``name``: loaded if finished, else computed by ``fn()`` and saved with its wall time."""
        if self.has(name):
            return self.load(name)
        t0 = time.perf_counter()
        payload = fn()
        self.save(name, payload, wall_s=time.perf_counter() - t0)
        return payload


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class _NoBar:
    """What ``--no-progress`` gets: a bar that does nothing."""

    def update(self, n: int = 1) -> None: ...
    def set_postfix_str(self, s: str) -> None: ...
    def close(self) -> None: ...
    def __enter__(self): return self
    def __exit__(self, *exc) -> None: ...


def progress_bar(enabled: bool, total: int | None, desc: str, unit: str = "stage"):
    """A tqdm bar (total and ETA when ``total`` is known), or a silent one when not ``enabled``."""
    if not enabled:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit)


# --------------------------------------------------------------------------------------------
# Worlds and eyes
# --------------------------------------------------------------------------------------------


class WorldsAndEyes:
    """A cache of worlds and eyes (each built once): the runner's, and a worker process's own.

    Args:
        world_spec: the command line's ``--world`` (None: each experiment's own ``world``).
        eye_factory: ``(world, grid_spacing_m, config) -> eye``; default :class:`~neuroant.vision.WorldView`.
    """

    def __init__(self, world_spec: str | None = None, eye_factory: Callable[[Any, float, Any], Any] | None = None):
        self.world_spec = world_spec
        self.eye_factory = eye_factory
        self._worlds: dict[tuple[str, int], Any] = {}
        self._eyes: dict[tuple[int, float, float], Any] = {}
        self.n_worlds_loaded = 0
        self.n_eyes_built = 0

    def world_name(self, config_world: str = "default") -> str:
        """The world a config's ``experiment.world`` means in this run (``resolve_world_name``)."""
        from neuroant.world import resolve_world_name

        return resolve_world_name(self.world_spec, config_world)

    def world(self, name: str | None = None, seed: int = 0):
        """The :class:`~neuroant.world.World` ``name`` ('default', 'empty' or a file), loaded once."""
        from neuroant.world import load_world

        key = ("default" if name is None else str(name), int(seed))
        if key not in self._worlds:
            self._worlds[key] = load_world(key[0], key[1])
            self.n_worlds_loaded += 1
        return self._worlds[key]

    def world_for(self, experiment) -> Any:
        """The world of an :class:`~neuroant.experiments.config.ExperimentConfig` in this run."""
        return self.world(self.world_name(experiment.world), experiment.world_seed)

    def eye(self, world, config, spacing_m: float | None = None):
        """The :class:`~neuroant.vision.WorldView` on ``world`` at ``config.vision.eye_height_m``, built once.

        ``spacing_m``: amplitude-grid spacing (m); default ``config.vision.grid_spacing_m``
        (0 = exact views). Rotated worlds: ``runner.eye(...).rotated(rad)`` shares the cache.
        """
        h = float(config.vision.eye_height_m)
        s = float(config.vision.grid_spacing_m if spacing_m is None else spacing_m)
        key = (id(world), h, s)
        if key not in self._eyes:
            if self.eye_factory is not None:
                eye = self.eye_factory(world, s, config)
            else:
                from neuroant.vision import WorldView

                eye = WorldView(world, eye_height_m=h, grid_spacing_m=s)
            self._eyes[key] = (world, eye)  # world kept: its id stays unique
            self.n_eyes_built += 1
        return self._eyes[key][1]


# --------------------------------------------------------------------------------------------
# The runner
# --------------------------------------------------------------------------------------------


class Runner(WorldsAndEyes):
    """One experiment run in ``out_dir``: its stage store, worlds and eyes, progress and outputs.

    Args:
        out_dir: output directory (created; checked first by :func:`.outputs.check_out_dir`).
        settings: every input of the run (see :func:`fingerprint`), a JSON-able mapping: a refused
            resume names the settings that differ.
        resume: continue the finished stages of a run with the same settings.
        overwrite: delete what a previous run in ``out_dir`` wrote (its layout only) and start afresh.
        progress: show progress bars.
        world_spec: the command line's ``--world`` (None: each experiment's own ``world``).
        eye_factory: ``(world, grid_spacing_m, config) -> eye`` (``amplitudes(xy)``, ``rotated(rad)``);
            default :class:`~neuroant.vision.WorldView`. Tests pass a synthetic eye; its name is
            part of the fingerprint.
        layout: the experiment's output files (glob patterns relative to ``out_dir``).

    Use it as a context manager around the run: a Ctrl-C becomes :class:`RunInterrupted` (what
    finished), and a run that fails before any stage finished removes the folder it created.
    """

    def __init__(self, out_dir: str | Path, settings: Mapping, resume: bool = False, progress: bool = True,
                 world_spec: str | None = None, overwrite: bool = False,
                 eye_factory: Callable[[Any, float, Any], Any] | None = None, layout: Sequence[str] = ()):
        self.out_dir = Path(out_dir)
        self.layout = tuple(layout)
        existed = check_out_dir(self.out_dir, resume, overwrite, self.layout)
        if overwrite and existed:
            clear_outputs(self.out_dir, self.layout)
        self._created = not existed
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if eye_factory is not None:
            settings = {**settings, "eye_factory": getattr(eye_factory, "__qualname__", type(eye_factory).__name__)}
        self.store = StageStore(self.out_dir, settings, resume)
        super().__init__(world_spec, eye_factory)
        self.progress = progress
        self.stage_wall_s: dict[str, float] = {}  # compute time of the stages run (not loaded) now
        self.planned: list[str] = []  # the stages of the run, once run_stages is called

    # ---- the run as a context: interrupts and failed starts -----------------------------------
    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            return False
        if self._created and not self.store.done:  # nothing to resume: leave no folder behind
            clear_outputs(self.out_dir, self.layout)
            for d in (self.store.dir, self.out_dir):
                remove_if_empty(d)
        if issubclass(exc_type, KeyboardInterrupt) and not isinstance(exc, RunInterrupted):
            raise RunInterrupted(self.finished(), self.out_dir) from None
        return False

    def finished(self) -> str:
        """What this run folder holds so far, in words (the Ctrl-C message)."""
        done = [n for n in self.planned if self.store.has(n)] if self.planned else self.store.names()
        total = len(self.planned) or len(done)
        if not done:
            return "no stage finished"
        if self.planned and len(done) == total:
            return f"all {total} stages finished, the outputs were not all written"
        shown = ", ".join(done[-3:])
        return f"{len(done)} of {total} stages finished ({'..., ' if len(done) > 3 else ''}{shown})"

    @property
    def stage_wall_all_runs_s(self) -> dict[str, float]:
        """Compute time of every finished stage, including those an earlier (interrupted) run computed."""
        return self.store.wall_s()

    # ---- stages and progress -----------------------------------------------------------------
    def bar(self, total: int | None, desc: str, unit: str = "stage"):
        """A progress bar (silent with ``progress=False``)."""
        return progress_bar(self.progress, total, desc, unit)

    def run_stages(self, stages: Sequence[tuple[str, Callable[[], Any]] | Stage], bar=None, workers: int = 1,
                   scheduler: Any = None) -> None:
        """Run (or reload) each stage; ``bar`` advances one per stage.

        ``stages``: :class:`~neuroant.experiments.parallel.Stage` objects or ``(name, fn)`` pairs
        (no needs, no worker task). A stage runs once the stages it needs have finished, else in
        the order given. ``workers=1`` and no ``scheduler``: in this process, one after the other.
        Otherwise each stage's ``task`` runs in a worker (:mod:`.executor`) and this process saves
        the stage files and the record; a failed stage lets the running ones finish and be saved,
        then raises :class:`~neuroant.experiments.parallel.StageFailed` (``--resume`` reruns it).
        """
        from neuroant.experiments import parallel

        plan = parallel.ordered([parallel.as_stage(s) for s in stages], self.store.has)
        self.planned = [st.name for st in plan]
        if workers == 1 and scheduler is None:
            for st in plan:
                if bar is not None:
                    bar.set_postfix_str(st.name)
                if not self.store.has(st.name):
                    self.store.run(st.name, st.fn)
                    self.stage_wall_s[st.name] = self.store.done[st.name]["wall_s"]
                if bar is not None:
                    bar.update(1)
            return
        parallel.run_parallel(self, plan, bar, workers, scheduler)

    def has(self, name: str) -> bool:
        return self.store.has(name)

    def load(self, name: str) -> Any:
        return self.store.load(name)

    # ---- atomic outputs ----------------------------------------------------------------------
    def path(self, rel: str | Path) -> Path:
        return self.out_dir / rel

    def record(self, *paths: str | Path) -> None:
        """Note files an experiment wrote itself (figures, a report: paths under ``out_dir``) in the run record."""
        for p in map(Path, paths):
            self.store.record_output(p.resolve().relative_to(self.out_dir.resolve()))

    def write_json(self, rel: str | Path, obj: Any) -> Path:
        self.store.record_output(rel)
        return atomic_write_json(self.path(rel), obj)

    def write_text(self, rel: str | Path, text: str) -> Path:
        self.store.record_output(rel)
        return atomic_write_text(self.path(rel), text)

    def write_csv(self, rel: str | Path, rows: Sequence[Mapping], columns: Iterable[str] | None = None) -> Path:
        self.store.record_output(rel)
        return write_csv(self.path(rel), rows, columns=None if columns is None else list(columns))

"""Output folders that never mix or lose runs, and the one-line Ctrl-C message.

A run writes into ``--out``. :func:`check_out_dir` (no side effects: it runs before anything is
computed or deleted) refuses an ``--out`` that is a file, lies under a file, is not writable, or
is a non-empty folder without ``--resume`` or ``--overwrite``. :func:`clear_outputs`
(``--overwrite``) deletes only what a run's *layout* owns:

- the experiment's own layout: glob patterns relative to ``--out`` (e.g. ``figures/*.png``,
  ``metrics.json``), passed by the experiment;
- the runner's record: ``state.json``, ``stages/*.pt`` and the files listed under ``outputs`` in
  ``state.json`` (what a previous run wrote, possibly another experiment's), each checked to lie
  inside ``--out``;
- the atomic writers' temporary leftovers (``.NAME.*.tmp``) in those folders.

Anything else (a user's notes, another tool's files) is left alone, and a non-empty folder that
holds no file of a run's layout is refused rather than "overwritten": it is not a run folder.

:class:`RunInterrupted` is what a Ctrl-C becomes once a run has started: it says what finished;
:func:`interrupt_line` adds the exact ``--resume`` command for the command line.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterable, Sequence
from pathlib import Path

from neuroant.paths import OutputPathError, check_output

__all__ = ["OutputDirError", "RunInterrupted", "check_out_dir", "clear_outputs", "interrupt_line",
           "owned_files", "resume_command"]

#: What the runner itself writes in every run folder.
RUNNER_LAYOUT = ("state.json", "stages/*.pt")
_TEMP = ".*.tmp"  # analysis.report's atomic writers: ``.<name>.<random>.tmp`` next to the target


class OutputDirError(OutputPathError):
    """``--out`` cannot take this run: it holds another run, or is not empty (the path itself is
    :func:`neuroant.paths.check_output`'s, which raises the parent :class:`OutputPathError`)."""


class RunInterrupted(KeyboardInterrupt):
    """A Ctrl-C during a run: still a :class:`KeyboardInterrupt` (it stops everything), with
    ``finished`` (what was saved and can be resumed) and ``out_dir``."""

    def __init__(self, finished: str, out_dir: str | Path):
        super().__init__(finished)
        self.finished, self.out_dir = finished, Path(out_dir)


def check_out_dir(out_dir: str | Path, resume: bool, overwrite: bool, layout: Sequence[str]) -> bool:
    """Raise :class:`OutputDirError` (naming the path) unless ``out_dir`` can take the run; no side effects.

    Returns whether ``out_dir`` already exists. ``layout``: the experiment's output patterns.
    """
    out = Path(out_dir)
    if resume and overwrite:
        raise OutputDirError("--resume and --overwrite exclude each other: continue a run, or start it afresh")
    check_output(out, "dir")  # the path itself: not a file, not under a file, writable
    if not out.exists() or not any(out.iterdir()) or resume:
        return out.exists()
    if not overwrite:
        what = "holds a run" if owned_files(out, layout) else "is not empty"
        raise OutputDirError(f"--out {out} {what}; add --resume to continue it, --overwrite to delete its "
                             "outputs and start afresh, or choose another --out")
    if not owned_files(out, layout):
        raise OutputDirError(f"--out {out} is not empty and holds no neuroant run (none of {', '.join(layout)}); "
                             "--overwrite deletes only a run's own files: choose an empty or new --out")
    return True


def _recorded(out: Path) -> list[str]:
    """The files a previous run recorded in ``state.json`` (none if it is missing or unreadable)."""
    try:
        state = json.loads((out / "state.json").read_text())
    except (OSError, ValueError):
        return []
    rec = state.get("outputs", []) if isinstance(state, dict) else []
    return [r for r in rec if isinstance(r, str)] if isinstance(rec, list) else []


def owned_files(out_dir: str | Path, layout: Iterable[str]) -> list[Path]:
    """The files in ``out_dir`` that a run owns (module docstring); only regular files inside it."""
    out = Path(out_dir)
    root = out.resolve()
    patterns = [*RUNNER_LAYOUT, *layout]
    files: set[Path] = set()
    for pat in patterns:
        files.update(out.glob(pat))
        parent = str(Path(pat).parent)
        files.update(out.glob(_TEMP if parent == "." else f"{parent}/{_TEMP}"))
    files.update(out / r for r in _recorded(out))
    mine = []
    for f in files:
        try:
            inside = f.resolve().is_relative_to(root) and f.resolve() != root
        except OSError:
            inside = False
        if inside and f.is_file() and not f.is_symlink():
            mine.append(f)
    return sorted(mine)


def clear_outputs(out_dir: str | Path, layout: Sequence[str]) -> list[Path]:
    """``--overwrite``: delete the files a run owns in ``out_dir`` (and its emptied subfolders)."""
    out = Path(out_dir)
    gone = owned_files(out, layout)
    for f in gone:
        f.unlink(missing_ok=True)
    subdirs = {f.parent for f in gone if f.parent != out}
    for d in sorted(subdirs, key=lambda p: len(p.parts), reverse=True):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()
    return gone


def remove_if_empty(out_dir: str | Path) -> None:
    """Remove ``out_dir`` if a failed start left it empty (it was created for the run)."""
    out = Path(out_dir)
    if out.is_dir() and not any(out.iterdir()):
        out.rmdir()


def resume_command(prog: str, argv: Sequence[str]) -> str:
    """The command line ``argv`` as a ``--resume`` of itself (``--overwrite`` dropped)."""
    args = [a for a in argv if a != "--overwrite"]
    if "--resume" not in args:
        args.append("--resume")
    return " ".join([prog, shlex.join(args)])


def interrupt_line(exc: BaseException, prog: str, argv: Sequence[str]) -> str:
    """The one line a Ctrl-C prints: what finished, and the exact command to continue."""
    if isinstance(exc, RunInterrupted):
        return f"interrupted: {exc.finished} (saved in {exc.out_dir}); continue with: {resume_command(prog, argv)}"
    return "interrupted before anything was saved; nothing to resume"

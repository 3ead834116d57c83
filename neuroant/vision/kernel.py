"""C backend of the sky renderer: ``_raster.c``, compiled on first use and run on view chunks in threads.

The kernel computes what :func:`neuroant.vision.render.coverage_chunks` computes, op for op in
float32 (atan2/atan in double, rounded to float; torch's are within 1 ulp): on the 160 reference
poses its sky masks equal the torch renderer's pixel for pixel, at ~150-200 us per view and core
(World.mat) instead of ~1,100. It is built with the system C compiler (``$CC``, else ``cc``;
~1-2 s) into a cache directory (``$NEUROANT_CACHE_DIR``, else ``$XDG_CACHE_HOME/neuroant``, else
``~/.cache/neuroant``) under a name keyed by the source, compiler, flags and platform, and loaded
once per process. Views are split among ``torch.get_num_threads()`` threads (ctypes releases the
GIL); each view is computed alone, so results depend neither on the batch nor on the threads.

Backends (``Eye(..., backend=)``): ``"c"`` needs the kernel (:class:`KernelUnavailableError`
otherwise); ``"torch"`` is the pure-torch renderer; ``"auto"`` (default) takes
``$NEUROANT_VISION_BACKEND`` if set (``auto``, ``c`` or ``torch``), else the kernel when it
builds, else torch after a RuntimeWarning naming the reason.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

from neuroant.errors import NeuroantError
from neuroant.vision.geometry import PanoramaSpec, VisionInputError
from neuroant.vision.render import _MIN_AREA_CCW, _MIN_AREA_CW, Coverage, Vertices

BACKENDS = ("auto", "c", "torch")
_SOURCE = Path(__file__).with_name("_raster.c")
# No -ffast-math or -march=native: IEEE float ops without FMA contraction give the same bits on
# every machine. -fno-math-errno and -fno-trapping-math change no result (errno and FP exception
# flags are never read); they let sqrtf inline and the vertex loop's selects vectorise.
_FLAGS = ("-O3", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math")
# Pixels (views x columns x rows) of coverage counts per chunk: 8 MB of float32 (64 full views)
# stay in cache for the encoder.
_MAX_CHUNK_PIXELS = 1 << 21
_TASKS_PER_THREAD = 4
# Encoded rows start at a multiple of this (see RasterKernel.coverage_chunks).
_ROW_BUCKET = 8


class KernelUnavailableError(NeuroantError, RuntimeError):
    """The C kernel could not be built or loaded; the message says why."""


def cache_dir() -> Path:
    """Where compiled kernels are kept."""
    if os.environ.get("NEUROANT_CACHE_DIR"):
        return Path(os.environ["NEUROANT_CACHE_DIR"])
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]) / "neuroant"
    return Path.home() / ".cache" / "neuroant"


def load_kernel() -> ctypes.CDLL:
    """The compiled kernel (built on first use); raises :class:`KernelUnavailableError`."""
    lib = _load(os.environ.get("CC") or "cc", str(cache_dir()))
    if isinstance(lib, str):
        raise KernelUnavailableError(lib)
    return lib


def resolve_backend(backend: str) -> str:
    """``"c"`` or ``"torch"``: the backend an :class:`~neuroant.vision.Eye` with ``backend`` runs."""
    if backend not in BACKENDS:
        raise VisionInputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "auto":
        backend = os.environ.get("NEUROANT_VISION_BACKEND") or "auto"
        if backend not in BACKENDS:
            raise VisionInputError(f"NEUROANT_VISION_BACKEND must be one of {BACKENDS}, got {backend!r}")
    if backend == "torch":
        return "torch"
    if backend == "c":
        load_kernel()
        return "c"
    cc, where = os.environ.get("CC") or "cc", str(cache_dir())
    if isinstance(_load(cc, where), str):
        _warn_fallback(cc, where)
        return "torch"
    return "c"


@functools.lru_cache(maxsize=None)
def _load(cc: str, where: str) -> ctypes.CDLL | str:
    """The kernel built by ``cc`` in ``where``, or why it is unavailable (once per process)."""
    try:
        source = _SOURCE.read_bytes()
    except OSError as err:
        return f"cannot read {_SOURCE}: {err}"
    build = [source, cc.encode(), " ".join(_FLAGS).encode(), platform.machine().encode(), platform.system().encode()]
    key = hashlib.sha256(b"\0".join(build)).hexdigest()[:16]
    path = Path(where) / f"_raster-{key}.so"
    if not path.exists():
        reason = _compile(cc, path)
        if reason is not None:
            return reason
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as err:
        return f"cannot load {path}: {err}"
    f = lib.neuroant_coverage
    p, i64, i32, f32 = ctypes.c_void_p, ctypes.c_int64, ctypes.c_int32, ctypes.c_float
    f.argtypes = [p, p, p, i64, p, i64, p, p, i64, i32, i32, i32, f32, f32, f32, f32, p, p]
    f.restype = ctypes.c_int
    return lib


def _compile(cc: str, path: Path) -> str | None:
    """Compile the kernel to ``path`` (atomically: a temporary name, then a rename); None or why not."""
    exe = shutil.which(cc)
    if exe is None:
        return f"C compiler {cc!r} not found (set $CC)"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".so")
        os.close(fd)
    except OSError as err:
        return f"cannot write the kernel cache {path.parent}: {err}"
    try:
        run = subprocess.run(
            [exe, *_FLAGS, "-o", tmp, str(_SOURCE), "-lm"], capture_output=True, text=True, timeout=120
        )
        if run.returncode != 0:
            return f"{cc} failed compiling {_SOURCE.name}: {run.stderr.strip()[-500:]}"
        os.chmod(tmp, 0o755)  # mkstemp made it private
        os.replace(tmp, path)
        return None
    except (OSError, subprocess.SubprocessError) as err:
        return f"{cc} failed compiling {_SOURCE.name}: {err}"
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@functools.lru_cache(maxsize=None)
def _warn_fallback(cc: str, where: str) -> None:
    """Warn once per (compiler, cache) that the torch renderer is used instead."""
    warnings.warn(
        f"neuroant.vision C kernel unavailable ({_load(cc, where)}); using the slower torch renderer",
        RuntimeWarning,
        stacklevel=4,
    )


def _float32(value: float) -> float:
    return float(torch.tensor(value, dtype=torch.float32))


class RasterKernel:
    """A world's triangles prepared for the kernel: unique vertices and a (3, T) index table.

    Vertices shared by triangles (~30% in World.mat) get their angles computed once per view.
    """

    def __init__(self, lib: ctypes.CDLL, verts: Vertices, spec: PanoramaSpec) -> None:
        self._fn = lib.neuroant_coverage
        self.spec = spec
        xyz = torch.stack([verts.x.T, verts.y.T, verts.dz.T], dim=2).reshape(-1, 3).contiguous()
        # Unique by bit pattern (not value: -0.0 and 0.0 may give different atan2).
        bits, inverse = torch.unique(xyz.view(torch.int32), dim=0, return_inverse=True)
        unique = bits.view(torch.float32)
        self._vx, self._vy, self._vdz = (unique[:, i].contiguous() for i in range(3))
        self._tri = inverse.to(torch.int32).reshape(-1, 3).T.contiguous()  # (3, T) vertex-major
        # The torch path's constants, rounded to float32 as its tensor ops round them.
        self._min_area_cw = float(
            torch.ones((), dtype=torch.float32) * (_MIN_AREA_CW - _MIN_AREA_CCW) + _MIN_AREA_CCW
        )
        self._px_per_rad = _float32(180.0 / torch.pi / spec.deg_per_px)
        self._row_top = _float32(spec.el_max_deg / spec.deg_per_px)
        self._pool: tuple[int, int, ThreadPoolExecutor] | None = None

    def coverage_chunks(self, xy: torch.Tensor, heading_rad: torch.Tensor | None):
        """Yield ``(views, Coverage)`` as :func:`neuroant.vision.render.coverage_chunks` does.

        ``views`` is a slice or an index tensor. Each view's rows start at its first covered row
        rounded down to a multiple of _ROW_BUCKET (views grouped by it): encodings, whose float
        rounding depends on the number of rows, then do not depend on the other views.
        """
        xy = xy.detach().to(torch.float32).contiguous()
        if heading_rad is not None:
            heading_rad = heading_rad.detach().to(torch.float32).contiguous()
        b, spec = xy.shape[0], self.spec
        n_sky = spec.n_sky_rows
        if self._tri.shape[1] == 0 or n_sky == 0 or b == 0:
            yield slice(0, b), Coverage(torch.zeros(b, spec.n_cols, 0), n_sky)
            return
        chunk = max(1, _MAX_CHUNK_PIXELS // (spec.n_cols * n_sky))
        for s in range(0, b, chunk):
            h = None if heading_rad is None else heading_rad[s : s + chunk]
            counts, row_min = self._coverage(xy[s : s + chunk], h)
            row0 = row_min.div(_ROW_BUCKET, rounding_mode="floor").mul_(_ROW_BUCKET)
            buckets = torch.unique(row0).tolist()
            if len(buckets) == 1:
                r = buckets[0]
                yield slice(s, s + counts.shape[0]), Coverage(counts[:, r:].transpose(1, 2), r)
                continue
            for r in buckets:
                idx = (row0 == r).nonzero().squeeze(1)
                yield idx + s, Coverage(counts.index_select(0, idx)[:, r:].transpose(1, 2), r)

    def _coverage(self, xy: torch.Tensor, heading_rad: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Counts ``(b, n_sky_rows, n_cols)`` float32 (rows outer: the kernel's cumulative sum
        vectorises across columns) and each view's first covered row ``(b,)`` int32."""
        b, spec = xy.shape[0], self.spec
        counts = torch.empty(b, spec.n_sky_rows, spec.n_cols)
        row_min = torch.empty(b, dtype=torch.int32)
        n_threads = max(1, min(torch.get_num_threads(), b))
        if n_threads == 1:
            status = [self._run(xy, heading_rad, counts, row_min, 0, b)]
        else:
            # A few view ranges per thread: a thread slowed by another process takes fewer.
            n_tasks = min(b, _TASKS_PER_THREAD * n_threads)
            bounds = [b * i // n_tasks for i in range(n_tasks + 1)]
            pool = self._executor(n_threads)
            ranges = zip(bounds[:-1], bounds[1:])
            tasks = [pool.submit(self._run, xy, heading_rad, counts, row_min, lo, hi) for lo, hi in ranges]
            status = [task.result() for task in tasks]
        if any(s != 0 for s in status):
            raise MemoryError("neuroant.vision C kernel: out of memory for its scratch buffers")
        return counts, row_min

    def _run(self, xy, heading_rad, counts, row_min, lo: int, hi: int) -> int:
        """Views [lo, hi) into their slices of ``counts`` and ``row_min`` (the GIL is released)."""
        spec = self.spec
        f32, i32 = 4, 4
        return self._fn(
            self._vx.data_ptr(),
            self._vy.data_ptr(),
            self._vdz.data_ptr(),
            self._vx.shape[0],
            self._tri.data_ptr(),
            self._tri.shape[1],
            xy.data_ptr() + 2 * f32 * lo,
            None if heading_rad is None else heading_rad.data_ptr() + f32 * lo,
            hi - lo,
            spec.n_cols,
            spec.n_circle,
            spec.n_sky_rows,
            self._px_per_rad,
            self._row_top,
            self._min_area_cw,
            _MIN_AREA_CCW,
            counts.data_ptr() + f32 * spec.n_sky_rows * spec.n_cols * lo,
            row_min.data_ptr() + i32 * lo,
        )

    def _executor(self, n_threads: int) -> ThreadPoolExecutor:
        """A pool of n_threads workers, kept between calls (rebuilt after a fork or a new count)."""
        key = (os.getpid(), n_threads)
        if self._pool is None or self._pool[:2] != key:
            if self._pool is not None and self._pool[0] == key[0]:
                self._pool[2].shutdown(wait=False)
            self._pool = (*key, ThreadPoolExecutor(n_threads, thread_name_prefix="neuroant-raster"))
        return self._pool[2]

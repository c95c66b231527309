"""Sweeps: evaluate a pure function over a grid or a sample of many configurations, in chunks.

A *space* (:class:`Grid`, :class:`Sample`, :class:`Points`, :class:`Product`) knows its size and
produces any range of its points on demand, deterministically, so nothing but the current chunk
is ever held in memory and a chunk can be regenerated anywhere (another process, another
machine, a resumed run). :func:`run` evaluates ``fn`` (a pure function of ONE point, vmapped
here; or of a batch with ``batched=True``) chunk by chunk:

- **both cores**: each chunk is split over the local devices (two host devices when the entry
  point set ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` before JAX started; the
  library never sets flags) and works with one device too (``devices=`` picks them; a function
  whose host callback may raise should run on one device: an exception on one host device
  leaves the other waiting in XLA's collectives);
- **bounded memory**: one chunk in flight per worker, results streamed to disk;
- **resumable, fault tolerant**: with ``out_dir`` every finished chunk is written atomically
  (temporary file + ``os.replace``) as ``chunk_<k>.npz`` (outputs if ``keep=True`` and the
  reduction partials; byte-deterministic) and then recorded with its SHA-256 in
  ``manifest.json`` (also replaced atomically). A rerun with the same space, chunk size and
  function name skips the recorded chunks whose checksum matches and recomputes the others
  (truncated, corrupted, missing, or written but not yet recorded when the process was killed),
  so an interrupted sweep loses nothing and the results are bit-identical to an uninterrupted
  run. A write error (disk full) stops the sweep with an ``OSError`` naming the chunk and keeps
  every finished chunk. An exclusive lock (``fcntl.flock`` on ``sweep.lock``, released by the
  OS when the process dies) refuses a second sweep on the same folder (:class:`SweepLockedError`);
- **streamed reductions**: per output leaf and per element, count of finite values, min, max,
  mean (float64 sums), and percentiles from a mergeable log-bucket sketch (DDSketch-style:
  bucket k holds (g^(k-1), g^k] for |x|, g = (1 + a) / (1 - a), separately for each sign, plus
  exact zeros; stored sparse). A percentile is within relative accuracy ``a`` (default 1e-3) of
  the order statistic of rank round(p/100 (n - 1)), clamped to the exact min/max; no range has
  to be known in advance. Partials are merged in chunk order, so the reductions are
  bit-identical however the chunks were scheduled or interrupted;
- **any executor**: ``executor`` may be any ``concurrent.futures.Executor`` (threads, a process
  pool with the ``spawn`` context) or a Dask ``distributed.Client`` (the ``dist`` extra), which
  spreads the chunks over processes or machines. Workers generate their own inputs and return
  outputs; only the driver writes files.

Deviation from ARCHITECTURE.md: this module calls ``jax.jit`` (it is the batching edge).
"""

from __future__ import annotations

import abc
import dataclasses
import errno
import hashlib
import io
import json
import math
import os
import sys
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path

import jax
import numpy as np

__all__ = [
    "Grid",
    "Sample",
    "Points",
    "Product",
    "SweepResult",
    "run",
    "load_outputs",
    "percentiles_from_sketch",
    "SweepLockedError",
]

MANIFEST = "manifest.json"
LOCK = "sweep.lock"
FORMAT_VERSION = 1


class SweepLockedError(RuntimeError):
    """Another sweep (another process or another open handle) holds the lock of ``out_dir``."""


# ----------------------------------------------------------------------------- spaces


class Space(abc.ABC):
    """A finite, indexable set of points. Subclasses define ``size``, ``points`` and ``describe``."""

    size: int

    @abc.abstractmethod
    def points(self, start: int, stop: int):
        """Points ``start..stop-1`` as a pytree of numpy arrays with a leading batch axis."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """A JSON-able description; its hash guards a resumed sweep against a changed space."""


def _digest(arrays) -> str:
    h = hashlib.sha256()
    for a in jax.tree_util.tree_leaves(arrays):
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


class Grid(Space):
    """The Cartesian product of named 1-D axes, last axis fastest (C order).

    Example: ``Grid(q1=np.linspace(-1, 1, 1000), length=np.linspace(0.2, 0.4, 100))``; a point
    is ``{"q1": scalar, "length": scalar}``.
    """

    def __init__(self, **axes):
        if not axes:
            raise ValueError("Grid needs at least one named axis")
        self.names = tuple(axes)
        self.axes = {}
        for k, v in axes.items():
            a = np.asarray(v)
            if a.ndim != 1 or a.size == 0:
                raise ValueError(
                    f"Grid axis {k!r} must be a non-empty 1-D array, got shape {a.shape}"
                )
            self.axes[k] = a
        self.shape = tuple(self.axes[k].size for k in self.names)
        self.size = int(np.prod(self.shape, dtype=np.int64))

    def points(self, start, stop):
        idx = np.unravel_index(np.arange(start, stop, dtype=np.int64), self.shape)
        return {k: self.axes[k][i] for k, i in zip(self.names, idx)}

    def describe(self):
        return {"type": "Grid", "shape": list(self.shape), "digest": _digest(self.axes)}


class Sample(Space):
    """``size`` random points from ``draw(rng, count) -> pytree of (count, ...) arrays``.

    Points are generated in blocks of ``block`` points, block b from
    ``np.random.default_rng([seed, b])``, so any range is reproducible in any process and in
    any order (the chunk size does not change the points).
    """

    def __init__(self, size: int, draw: Callable, seed: int = 0, block: int = 4096, name: str = ""):
        if int(size) < 1:
            raise ValueError(f"Sample size must be >= 1, got {size}")
        if int(block) < 1:
            raise ValueError(f"Sample block must be >= 1, got {block}")
        self.size, self.draw, self.seed, self.block = int(size), draw, int(seed), int(block)
        self.name = name or getattr(draw, "__qualname__", "draw")

    def _block(self, b):
        n = min(self.block, self.size - b * self.block)
        return self.draw(np.random.default_rng([self.seed, b]), n)

    def points(self, start, stop):
        b0, b1 = start // self.block, (stop - 1) // self.block
        parts = [self._block(b) for b in range(b0, b1 + 1)]
        cat = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *parts)
        off = start - b0 * self.block
        return jax.tree_util.tree_map(lambda x: x[off : off + stop - start], cat)

    def describe(self):
        probe = self.draw(np.random.default_rng([self.seed, 0]), 1)
        return {
            "type": "Sample",
            "size": self.size,
            "seed": self.seed,
            "block": self.block,
            "draw": self.name,
            "digest": _digest(probe),
        }


class Points(Space):
    """Explicit points: a pytree of arrays sharing a leading axis."""

    def __init__(self, data):
        leaves = jax.tree_util.tree_leaves(data)
        if not leaves:
            raise ValueError("Points needs at least one array")
        n = {np.shape(x)[0] if np.ndim(x) else None for x in leaves}
        if len(n) != 1 or None in n:
            raise ValueError(
                f"Points arrays must share a leading axis, got sizes {sorted(map(str, n))}"
            )
        self.data = jax.tree_util.tree_map(np.asarray, data)
        self.size = int(n.pop())

    def points(self, start, stop):
        return jax.tree_util.tree_map(lambda x: x[start:stop], self.data)

    def describe(self):
        return {"type": "Points", "size": self.size, "digest": _digest(self.data)}


class Product(Space):
    """All pairs (a, b) of two spaces, e.g. poses x designs; b varies fastest. A point is (a, b)."""

    def __init__(self, a: Space, b: Space):
        self.a, self.b = a, b
        self.size = a.size * b.size

    def points(self, start, stop):
        idx = np.arange(start, stop, dtype=np.int64)
        ia, ib = idx // self.b.size, idx % self.b.size
        pa = _gather(self.a, ia)
        pb = _gather(self.b, ib)
        return (pa, pb)

    def describe(self):
        return {"type": "Product", "a": self.a.describe(), "b": self.b.describe()}


def _gather(space: Space, idx: np.ndarray):
    """Points of ``space`` at sorted-with-repeats indices ``idx`` (a contiguous range, repeated)."""
    lo, hi = int(idx.min()), int(idx.max()) + 1
    pts = space.points(lo, hi)
    return jax.tree_util.tree_map(lambda x: x[idx - lo], pts)


# ----------------------------------------------------------------------------- reductions


def _leaf_names(tree) -> list[str]:
    paths = jax.tree_util.tree_flatten_with_path(tree)[0]
    names = []
    for path, _ in paths:
        s = jax.tree_util.keystr(path) or "out"
        s = "".join(ch if ch.isalnum() or ch in "_." else "_" for ch in s).strip("_") or "out"
        names.append(s)
    if len(set(names)) != len(names):
        names = [f"{n}_{i}" for i, n in enumerate(names)]
    return names


_KEY_OFFSET = 1 << 20  # > |log_gamma(x)| for every finite nonzero float64 at gamma >= 1 + 2e-4


def _sketch_gamma(rel_accuracy: float) -> float:
    return (1.0 + rel_accuracy) / (1.0 - rel_accuracy)


def _sketch_codes(v: np.ndarray, gamma: float) -> np.ndarray:
    """Log-bucket codes, monotone in the value: 0 for 0, +-(ceil(log_gamma |v|) + offset)."""
    mag = np.abs(v)
    with np.errstate(divide="ignore"):
        k = np.ceil(np.log(np.where(mag > 0, mag, 1.0)) / np.log(gamma)).astype(np.int64)
    code = k + _KEY_OFFSET
    return np.where(mag > 0, np.where(v > 0, code, -code), 0)


def _partials(x: np.ndarray, gamma: float | None) -> dict:
    """Per-element partial reductions of x (B, ...) over its batch axis.

    count/sum/min/max of the finite values; with ``gamma`` a sparse log-bucket sketch
    (DDSketch-style): for each element the (element, bucket code, count) triples.
    """
    x = np.asarray(x)
    xf = np.asarray(x, np.float64)  # no copy when x is float64 already
    fin = np.isfinite(xf)
    big = np.finfo(np.float64).max
    if fin.all():  # the common case: plain reductions, no masked temporaries
        out = {
            "count": np.full(xf.shape[1:], xf.shape[0], np.int64),
            "sum": xf.sum(axis=0),
            "min": xf.min(axis=0) if xf.shape[0] else np.full(xf.shape[1:], big),
            "max": xf.max(axis=0) if xf.shape[0] else np.full(xf.shape[1:], -big),
        }
    else:
        out = {
            "count": fin.sum(axis=0).astype(np.int64),
            "sum": np.where(fin, xf, 0.0).sum(axis=0),
            "min": np.where(fin, xf, big).min(axis=0),
            "max": np.where(fin, xf, -big).max(axis=0),
        }
    if gamma is not None:
        flat = xf.reshape(xf.shape[0], -1)
        ff = fin.reshape(flat.shape)
        elem = np.broadcast_to(np.arange(flat.shape[1]), flat.shape)[ff]
        code = _sketch_codes(flat[ff], gamma)
        out["sketch"] = _sketch_compact(elem, code, np.ones_like(code))
    return out


def _compact_keys(elem, code, count):
    """Unique (elem, code) with summed counts, by a dense bincount over the span when small."""
    cmin = int(code.min())
    width = int(code.max()) - cmin + 1
    key = elem * width + (code - cmin)
    kmin = int(key.min())
    span = int(key.max()) - kmin + 1
    if span <= max(1 << 22, 8 * key.size):
        cnt = np.bincount(key - kmin, weights=count, minlength=span)
        uk = np.flatnonzero(cnt) + kmin
        cnt = np.rint(cnt[uk - kmin]).astype(np.int64)
    else:
        uk, inv = np.unique(key, return_inverse=True)
        cnt = np.zeros(len(uk), np.int64)
        np.add.at(cnt, inv.reshape(-1), count)
    return uk // width, uk % width + cmin, cnt


def _sketch_compact(elem, code, count) -> np.ndarray:
    """(3, n) int64 rows (element, code, count), unique (element, code), sorted by both.

    Positive, negative and zero codes are compacted separately (each spans a few decades of
    buckets, so a dense ``bincount`` does it; a sort otherwise).
    """
    elem = np.asarray(elem, np.int64).reshape(-1)
    if elem.size == 0:
        return np.zeros((3, 0), np.int64)
    code = np.asarray(code, np.int64).reshape(-1)
    count = np.broadcast_to(np.asarray(count, np.int64), elem.shape)
    parts = []
    for sel in (code < 0, code == 0, code > 0):
        if np.any(sel):
            parts.append(_compact_keys(elem[sel], code[sel], count[sel]))
    e, c, n = (np.concatenate(x) for x in zip(*parts))
    order = np.lexsort((c, e))
    return np.stack([e[order], c[order], n[order]])


def _merge(acc: dict | None, p: dict) -> dict:
    if acc is None:
        return {k: np.array(v) for k, v in p.items()}
    out = {
        "count": acc["count"] + p["count"],
        "sum": acc["sum"] + p["sum"],
        "min": np.minimum(acc["min"], p["min"]),
        "max": np.maximum(acc["max"], p["max"]),
    }
    if "sketch" in acc:
        both = np.concatenate([acc["sketch"], p["sketch"]], axis=1)
        out["sketch"] = _sketch_compact(both[0], both[1], both[2])
    return out


def percentiles_from_sketch(sketch, shape, lo, hi, percentiles, rel_accuracy) -> np.ndarray:
    """Percentiles (in %) from a log-bucket sketch; each within ``rel_accuracy`` (relative) of
    the order statistic of rank round(p/100 (n - 1)), clamped to the exact [lo, hi].

    Returns (len(percentiles), *shape); NaN where no finite value was seen.

    Raises:
        ValueError: naming the argument: a sketch that is not three equal-length 1-D integer
        arrays (element, code, count) or their (3, K) stack, a shape that is not a tuple of ints >= 0, lo / hi that
        are not real arrays broadcasting to it, percentiles / rel_accuracy as :func:`run`.
    """
    from jaxkin.numerics import real_array

    percentiles, rel_accuracy = _check_percentiles(percentiles, rel_accuracy)
    if not isinstance(shape, tuple | list) or not all(
        isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 0 for n in shape
    ):
        raise ValueError(f"shape must be a tuple of ints >= 0 (the output's shape), got {shape!r}")
    shape = tuple(int(n) for n in shape)
    bounds = {}
    for name, v in (("lo", lo), ("hi", hi)):
        v = np.asarray(real_array(v, name), np.float64)
        try:
            bounds[name] = np.broadcast_to(v, shape).reshape(-1)
        except ValueError:
            raise ValueError(f"{name} must broadcast to shape {shape}, got {v.shape}") from None
    lo_f, hi_f = bounds["lo"], bounds["hi"]
    parts = None
    if isinstance(sketch, np.ndarray) and sketch.ndim == 2 and sketch.shape[0] == 3:
        parts = list(sketch)  # the (3, K) array a sweep's reductions store
    elif isinstance(sketch, tuple | list) and len(sketch) == 3:
        parts = [np.asarray(x) for x in sketch]
    if parts is None or any(
        x.ndim != 1 or x.dtype.kind not in "iu" or x.shape != parts[0].shape for x in parts
    ):
        raise ValueError(
            "sketch must be (element, code, count): three 1-D integer arrays of equal length "
            f"or their (3, K) stack, got {type(sketch).__name__}"
        )
    elem, code, cnt = parts
    gamma = _sketch_gamma(rel_accuracy)
    size = int(np.prod(shape, dtype=np.int64))
    out = np.full((len(percentiles), size), np.nan)
    for j in range(size):
        sel = elem == j
        c, n = code[sel], cnt[sel]
        total = int(n.sum())
        if total == 0:
            continue
        order = np.argsort(c, kind="stable")
        c, cum = c[order], np.cumsum(n[order])
        for r, pc in enumerate(percentiles):
            rank = int(round(pc / 100.0 * (total - 1)))  # 0-based
            b = int(np.searchsorted(cum, rank + 1, side="left"))
            cb = int(c[b])
            if cb == 0:
                v = 0.0
            else:
                k = abs(cb) - _KEY_OFFSET
                v = np.sign(cb) * 2.0 * gamma**k / (gamma + 1.0)  # bucket (g^(k-1), g^k] centre
            out[r, j] = min(max(v, lo_f[j]), hi_f[j])
    return out.reshape((len(percentiles),) + tuple(shape))


def _finalise(acc: dict, percentiles, rel_accuracy) -> dict:
    cnt = acc["count"]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(cnt > 0, acc["sum"] / np.maximum(cnt, 1), np.nan)
    mn = np.where(cnt > 0, acc["min"], np.nan)
    mx = np.where(cnt > 0, acc["max"], np.nan)
    out = {"count": cnt, "min": mn, "max": mx, "mean": mean}
    if "sketch" in acc:
        P = percentiles_from_sketch(acc["sketch"], np.shape(cnt), mn, mx, percentiles, rel_accuracy)
        for r, pc in enumerate(percentiles):
            out[f"p{pc:g}"] = P[r]
    return out


# ----------------------------------------------------------------------------- evaluation

_JIT_CACHE: dict = {}


def _evaluator(fn, batched: bool):
    """jit(vmap(fn)) (or jit(fn)), cached per process, split over the local devices."""
    key = (id(fn), batched)
    hit = _JIT_CACHE.get(key)
    if hit is not None and hit[0] is fn:
        return hit[1]
    f = fn if batched else jax.vmap(fn)
    jf = jax.jit(f)
    _JIT_CACHE[key] = (fn, jf)
    return jf


def _evaluate(fn, batched: bool, pts, n_real: int, size: int, devices=None):
    """Dispatch one chunk on the local devices (padded to ``size`` points: one compilation)."""
    devs = list(jax.local_devices() if devices is None else devices)
    nd = len(devs)
    n = jax.tree_util.tree_leaves(pts)[0].shape[0]
    n_pad = math.ceil(max(size, n) / nd) * nd
    if n_pad != n:
        pts = jax.tree_util.tree_map(
            lambda x: np.concatenate([x, np.repeat(x[-1:], n_pad - n, axis=0)]), pts
        )
    if nd > 1:
        mesh = jax.sharding.Mesh(np.array(devs), ("batch",))
        sh = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
        pts = jax.device_put(pts, sh)
    out = _evaluator(fn, batched)(pts)
    return out, n_real


def _to_numpy(out, n_real):
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[:n_real], out)


def _chunk_task(fn, batched, space, start, stop, size):
    """Run one chunk (in a worker): returns numpy outputs."""
    out, n_real = _evaluate(fn, batched, space.points(start, stop), stop - start, size)
    return _to_numpy(out, n_real)


# ----------------------------------------------------------------------------- files


_TMP = ".tmp"  # suffix of the temporary files (removed by the next run that takes the lock)
_EPOCH = (
    1980,
    1,
    1,
    0,
    0,
    0,
)  # fixed zip member time: a chunk file's bytes depend on its data only


def _npz_bytes(arrays: dict) -> bytes:
    """An uncompressed ``.npz`` (as ``np.savez`` writes) with fixed member times: deterministic."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for key, val in arrays.items():
            info = zipfile.ZipInfo(key + ".npy", date_time=_EPOCH)
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(val), allow_pickle=False)
    return buf.getvalue()


def _write_bytes_atomic(path: Path, data: bytes):
    """Write ``data`` to ``path`` atomically: a temporary file beside it, then ``os.replace``.

    A kill at any moment leaves either the old file or the new one (and maybe a stale temporary
    file); an ``OSError`` (disk full) removes the temporary file and propagates.
    """
    tmp = path.with_name(path.name + _TMP)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _file_sha256(path: Path) -> str | None:
    """SHA-256 of the file's bytes, or None when it cannot be read."""
    try:
        return _sha256(path.read_bytes())
    except OSError:
        return None


def _atomic_json(path: Path, obj):
    _write_bytes_atomic(path, json.dumps(obj, indent=1, sort_keys=True).encode())


def _read_manifest(out_path: Path) -> dict | None:
    """The manifest of ``out_path`` (None if absent); ``ValueError`` naming it if unreadable."""
    mp = out_path / MANIFEST
    if not mp.exists():
        return None
    try:
        man = json.loads(mp.read_text())
        if not isinstance(man, dict) or not isinstance(man.get("spec"), dict):
            raise ValueError("no 'spec' table")
    except (ValueError, UnicodeDecodeError) as e:
        raise ValueError(
            f"out_dir {out_path}: {MANIFEST} is damaged ({e}); delete the folder to start over"
        ) from None
    return man


class _Lock:
    """An exclusive, non-blocking ``flock`` on ``out_dir/sweep.lock`` (no-op without fcntl)."""

    def __init__(self, out_path: Path):
        self.path = out_path / LOCK
        self.fh = None
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return
        fh = open(self.path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            fh.seek(0)
            holder = fh.read().strip() or "unknown"
            fh.close()
            if e.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise SweepLockedError(
                    f"out_dir {out_path} is in use by another sweep (lock {self.path} held by "
                    f"pid {holder}); wait for it to finish or use another out_dir"
                ) from None
            raise
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        self.fh = fh

    def release(self):
        if self.fh is not None:
            self.fh.close()  # closing the last descriptor releases the flock
            self.fh = None


def _chunk_path(out_dir: Path, k: int) -> Path:
    return out_dir / f"chunk_{k:06d}.npz"


@dataclasses.dataclass
class SweepResult:
    """What :func:`run` returns.

    Attributes:
        reductions: {output name: {"count", "min", "max", "mean", "p<x>"...: arrays}}.
        names: output leaf names (the keys in the chunk files, prefixed ``out/``).
        n: number of points; chunk: points per chunk; n_chunks.
        computed: chunks computed in this call (the others were on disk).
        out_dir: where the chunks are (None: in memory).
        outputs: the outputs as one pytree (only when ``keep`` and no ``out_dir``).
        recomputed: chunks found on disk but damaged (checksum mismatch, unreadable) or not yet
            recorded in the manifest (the process was killed between the two writes); they were
            computed again (a subset of ``computed``).
    """

    reductions: dict
    names: list
    n: int
    chunk: int
    n_chunks: int
    computed: list
    out_dir: Path | None = None
    outputs: object = None
    recomputed: list = dataclasses.field(default_factory=list)


def load_outputs(out_dir, names: Sequence[str] | None = None) -> dict:
    """Concatenate the kept outputs of a finished sweep: {name: (n, ...) array} (fits in memory?)."""
    out_dir = Path(out_dir)
    man = _read_manifest(out_dir)
    if man is None:
        raise ValueError(f"out_dir {out_dir} holds no {MANIFEST} (not a sweep folder)")
    names = list(names or man["names"])
    sums = man.get("chunks", {})
    parts: dict = {k: [] for k in names}
    for k in range(man["spec"]["n_chunks"]):
        path = _chunk_path(out_dir, k)
        data = path.read_bytes() if path.exists() else None
        if data is None or (str(k) in sums and _sha256(data) != sums[str(k)]):
            raise ValueError(
                f"sweep chunk {path} is missing or damaged (checksum mismatch); rerun the sweep "
                "with the same arguments to recompute it"
            )
        with np.load(io.BytesIO(data)) as z:
            for nm in names:
                parts[nm].append(z[f"out/{nm}"])
    return {nm: np.concatenate(v) for nm, v in parts.items()}


def _progress(total, initial, enabled, desc):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=desc, file=sys.stderr, leave=False)


# ----------------------------------------------------------------------------- run, in steps


def _check_arguments(chunk, percentiles, rel_accuracy):
    """Raise ``ValueError`` naming the parameter for a bad chunk, percentile or accuracy."""
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
    _check_percentiles(percentiles, rel_accuracy)


def _check_percentiles(percentiles, rel_accuracy):
    """``percentiles`` as a tuple of floats in [0, 100] and ``rel_accuracy`` as a float in
    [2e-4, 0.5], else ``ValueError`` naming the parameter (None, strings, arrays included)."""
    from jaxkin.numerics import real_array

    ra = float(np.asarray(real_array(rel_accuracy, "rel_accuracy", ())))
    if not 2e-4 <= ra <= 0.5:
        raise ValueError(f"rel_accuracy must lie in [2e-4, 0.5], got {rel_accuracy}")
    pc = np.asarray(real_array(percentiles, "percentiles"), float)
    if pc.ndim != 1 or not np.all((pc >= 0) & (pc <= 100)):
        raise ValueError(f"percentiles must be a sequence of values in [0, 100], got {percentiles}")
    return tuple(pc.tolist()), ra


@dataclasses.dataclass(frozen=True)
class _Plan:
    """The chunks of a sweep and the spec that a resumed run must match.

    Attributes:
        spec: the manifest's ``spec`` (space description, sizes, function name, options).
        bounds: (start, stop) of every chunk, in chunk order.
        csize: every chunk is padded to this many points (one compilation).
    """

    spec: dict
    bounds: list
    csize: int

    @property
    def n(self) -> int:
        return self.spec["n"]

    @property
    def n_chunks(self) -> int:
        return self.spec["n_chunks"]


def _plan_chunks(space, chunk, name, keep, percentiles, rel_accuracy) -> _Plan:
    """Split ``space`` into chunks of ``chunk`` points and describe the sweep (its spec)."""
    n = int(space.size)
    n_chunks = math.ceil(n / chunk)
    spec = {
        "version": FORMAT_VERSION,
        "space": space.describe(),
        "n": n,
        "chunk": chunk,
        "n_chunks": n_chunks,
        "fn": name,
        "keep": bool(keep),
        "rel_accuracy": float(rel_accuracy),
        "percentiles": [float(p) for p in percentiles],
    }
    bounds = [(k * chunk, min(n, (k + 1) * chunk)) for k in range(n_chunks)]
    return _Plan(spec=spec, bounds=bounds, csize=min(chunk, n))


def _chunk_ok(path: Path, names, keep) -> bool:
    """A chunk file of a legacy manifest (no checksums) loads and holds every expected array."""
    try:
        with np.load(path) as z:
            need = {f"red/{nm}/count" for nm in names} | (
                {f"out/{nm}" for nm in names} if keep else set()
            )
            if not need <= set(z.files):
                return False
            for key in z.files:
                _ = z[key]  # reads the member: a truncated or corrupted file raises here
        return True
    except Exception:
        return False


def _scan_resume(out_path: Path | None, plan: _Plan):
    """(manifest or None, chunks verified on disk, chunks on disk but damaged or unrecorded).

    Refuses a folder holding a different sweep. A chunk counts as done when the manifest records
    it and the file's SHA-256 matches; the others are recomputed.
    """
    if out_path is None:
        return None, set(), set()
    for tmp in out_path.glob("*" + _TMP):  # left by a killed run (we hold the lock)
        tmp.unlink()
    man = _read_manifest(out_path)
    if man is not None and man.get("spec") != plan.spec:
        raise ValueError(
            f"out_dir {out_path} holds a different sweep (manifest spec {man.get('spec')}); "
            "use a new out_dir or delete it"
        )
    on_disk = {k for k in range(plan.n_chunks) if _chunk_path(out_path, k).exists()}
    if man is None or "names" not in man:
        return None, set(), on_disk
    if "chunks" not in man:  # a manifest written before checksums: adopt the chunks that load
        man["chunks"] = {}
        for k in sorted(on_disk):
            path = _chunk_path(out_path, k)
            if _chunk_ok(path, man["names"], plan.spec["keep"]):
                man["chunks"][str(k)] = _file_sha256(path)
    sums = man["chunks"]
    done = {
        k
        for k in on_disk
        if str(k) in sums and _file_sha256(_chunk_path(out_path, k)) == sums[str(k)]
    }
    for k in list(sums):  # forget the damaged ones: a kill before their rewrite keeps them out
        if int(k) not in done:
            del sums[k]
    bad = on_disk - done
    return man, done, bad


class _Store:
    """Where finished chunks go: reduce each, write it (file or memory), tick the bar.

    The output names and which outputs are sketched come from the manifest of a resumed sweep,
    or are fixed by chunk 0 (:meth:`setup`, which writes the manifest).
    """

    def __init__(self, plan: _Plan, out_path, man, keep, percentiles, rel_accuracy, bar):
        self.plan, self.out_path, self.keep, self.bar = plan, out_path, keep, bar
        self.percentiles = percentiles
        self.gamma = _sketch_gamma(float(rel_accuracy))
        self.names: list | None = man["names"] if man else None
        self.sketched: dict | None = man.get("sketched") if man else None
        self.sums: dict = dict(man["chunks"]) if man else {}
        self.partials: dict[int, dict] = {}
        self.kept: dict[int, dict] = {}
        self.computed: list[int] = []

    def setup(self, outputs):
        """Fix the output names and which are sketched from chunk 0; write the manifest."""
        leaves = jax.tree_util.tree_leaves(outputs)
        self.names = _leaf_names(outputs)
        self.sketched = {
            nm: bool(self.percentiles) and np.issubdtype(np.asarray(x).dtype, np.floating)
            for nm, x in zip(self.names, leaves)
        }
        if self.out_path is not None:
            self._write_manifest()

    def _write_manifest(self):
        man = {
            "spec": self.plan.spec,
            "names": self.names,
            "sketched": self.sketched,
            "chunks": self.sums,
        }
        _atomic_json(self.out_path / MANIFEST, man)

    def _write_chunk(self, k, arrays):
        """Chunk file, then its checksum in the manifest (each atomic); OSError names the chunk."""
        path = _chunk_path(self.out_path, k)
        try:
            data = _npz_bytes(arrays)
            _write_bytes_atomic(path, data)
            self.sums[str(k)] = _sha256(data)
            self._write_manifest()
        except OSError as e:
            self.sums.pop(str(k), None)
            kept = len(self.sums)
            raise OSError(
                e.errno,
                f"sweep {self.plan.spec['fn']!r}: could not write chunk {k} ({path}): "
                f"{e.strerror or e}; the {kept} finished chunks in {self.out_path} are kept "
                "and a rerun with the same arguments resumes from them",
            ) from e

    def finish(self, k, outputs):
        """Reduce chunk ``k``, store it (an atomic ``chunk_<k>.npz`` or memory), tick."""
        leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(outputs)]
        p = {
            nm: _partials(x, self.gamma if self.sketched[nm] else None)
            for nm, x in zip(self.names, leaves)
        }
        if self.out_path is not None:
            arrays = {}
            for nm, d in p.items():
                for s, v in d.items():
                    arrays[f"red/{nm}/{s}"] = v
            if self.keep:
                for nm, x in zip(self.names, leaves):
                    arrays[f"out/{nm}"] = x
            self._write_chunk(k, arrays)
        else:
            self.partials[k] = p
            if self.keep:
                self.kept[k] = outputs
        self.computed.append(k)
        if self.bar is not None:
            self.bar.update(1)

    def chunk_partials(self, k) -> dict:
        """The reduction partials of chunk ``k`` (from its file or from memory)."""
        if self.out_path is None:
            return self.partials[k]
        with np.load(_chunk_path(self.out_path, k)) as z:
            return {
                nm: {
                    s: z[f"red/{nm}/{s}"]
                    for s in ("count", "sum", "min", "max", "sketch")
                    if f"red/{nm}/{s}" in z.files
                }
                for nm in self.names
            }


def _compute_first(fn, batched, space, plan, pool, devices, store, todo):
    """Compute chunk 0 (it fixes the output names) unless a manifest names them; the rest of todo."""
    if store.names is not None:
        return todo
    s0, e0 = plan.bounds[0]
    if pool is None:
        out0 = _to_numpy(
            *_evaluate(fn, batched, space.points(s0, e0), e0 - s0, plan.csize, devices)
        )
    else:
        out0 = pool.submit(_chunk_task, fn, batched, space, s0, e0, plan.csize).result()
    store.setup(out0)
    store.finish(0, out0)
    return [k for k in todo if k != 0]


def _compute_local(fn, batched, space, plan, devices, store, todo):
    """This process: dispatch chunk k + 1 (asynchronous) before reducing/writing chunk k."""
    pending = None
    for k in todo:
        s, e = plan.bounds[k]
        try:
            cur = (k, _evaluate(fn, batched, space.points(s, e), e - s, plan.csize, devices))
        except BaseException:
            if pending is not None:  # keep the finished chunk, then stop
                store.finish(pending[0], _to_numpy(*pending[1]))
            raise
        if pending is not None:
            store.finish(pending[0], _to_numpy(*pending[1]))
        pending = cur
    if pending is not None:
        store.finish(pending[0], _to_numpy(*pending[1]))


def _compute_executor(fn, batched, space, plan, pool, max_in_flight, store, todo):
    """An executor: at most ``max_in_flight`` chunks submitted; finished ones stored as they come."""
    import concurrent.futures as cf

    limit = max_in_flight or 4
    it = iter(todo)
    inflight = {}
    for k in it:
        inflight[pool.submit(_chunk_task, fn, batched, space, *plan.bounds[k], plan.csize)] = k
        if len(inflight) >= limit:
            break
    while inflight:
        fin, _ = cf.wait(list(inflight), return_when=cf.FIRST_COMPLETED)
        for f in fin:
            k = inflight.pop(f)
            store.finish(k, f.result())
            nxt = next(it, None)
            if nxt is not None:
                task = pool.submit(_chunk_task, fn, batched, space, *plan.bounds[nxt], plan.csize)
                inflight[task] = nxt


def _reduce(store: _Store, plan: _Plan, percentiles, rel_accuracy):
    """(reductions, outputs): partials merged in chunk order (bit-identical however the chunks
    were scheduled); the outputs concatenated when they were kept in memory, else None."""
    names = store.names
    acc: dict = {nm: None for nm in names}
    for k in range(plan.n_chunks):
        p = store.chunk_partials(k)
        for nm in names:
            acc[nm] = _merge(acc[nm], p[nm])
    reductions = {nm: _finalise(acc[nm], tuple(percentiles), float(rel_accuracy)) for nm in names}
    outputs = None
    if store.out_path is None and store.keep:
        outputs = jax.tree_util.tree_map(
            lambda *xs: np.concatenate(xs), *[store.kept[k] for k in range(plan.n_chunks)]
        )
    return reductions, outputs


def run(
    fn: Callable,
    space: Space,
    chunk: int = 65536,
    out_dir: str | os.PathLike | None = None,
    keep: bool = True,
    executor=None,
    batched: bool = False,
    percentiles: Sequence[float] = (1, 5, 50, 95, 99),
    rel_accuracy: float = 1e-3,
    max_in_flight: int | None = None,
    progress: bool = True,
    name: str | None = None,
    devices=None,
) -> SweepResult:
    """Evaluate ``fn`` at every point of ``space``, chunk by chunk; stream reductions; resume.

    Steps: plan the chunks, scan ``out_dir`` for a resumable sweep, compute chunk 0 (it fixes
    the output names) then the others (locally with one chunk of look-ahead, or on the
    executor), each reduced and written (chunk file, manifest) as it finishes, and merge the
    partials in chunk order.

    Args:
        fn: pure function of one point (a pytree as ``space`` yields it) returning a pytree of
            arrays; with ``batched=True`` a function of a batch (leading axis) instead.
        space: a :class:`Grid`, :class:`Sample`, :class:`Points` or :class:`Product`.
        chunk: points per chunk (bounds the memory: inputs, outputs and temporaries of one chunk
            per worker).
        out_dir: folder for ``manifest.json`` and ``chunk_<k>.npz``; a rerun resumes. None: keep
            everything in memory (no resume).
        keep: store the outputs (else only the reduction partials).
        executor: None (this process, all local devices), a ``concurrent.futures.Executor``, or a
            Dask ``distributed.Client``.
        percentiles: in %, from the log-bucket sketch (see the module docstring); () for none.
        rel_accuracy: relative accuracy of the percentile sketch (bucket ratio
            (1 + a) / (1 - a)); between 2e-4 and 0.5.
        max_in_flight: chunks submitted at once to an executor (default 2 + its workers, or 4).
        progress: a tqdm bar on stderr.
        name: the function's name in the manifest (default ``fn.__qualname__``).
        devices: local devices a chunk is split over without an executor (default: all).
    Returns:
        :class:`SweepResult`.
    Raises:
        ValueError: a bad chunk/percentile/rel_accuracy, or an ``out_dir`` holding a different
            sweep or a damaged manifest.
        SweepLockedError: another sweep holds ``out_dir``'s lock.
        OSError: a chunk or the manifest could not be written (e.g. disk full); the message
            names the chunk, and every finished chunk stays on disk for a rerun.
    """
    _check_arguments(chunk, percentiles, rel_accuracy)
    if not isinstance(space, Space):
        raise ValueError(
            f"space must be a sweep.Grid, Sample, Points or Product, got {type(space).__name__}"
        )
    name = name or getattr(fn, "__qualname__", type(fn).__name__)
    plan = _plan_chunks(space, chunk, name, keep, percentiles, rel_accuracy)
    out_path = None if out_dir is None else Path(out_dir)
    lock = None
    if out_path is not None:
        out_path.mkdir(parents=True, exist_ok=True)
        lock = _Lock(out_path)
    try:
        man, done, bad = _scan_resume(out_path, plan)
        pool = executor.get_executor() if hasattr(executor, "get_executor") else executor
        bar = _progress(plan.n_chunks, len(done), progress, desc=f"sweep {name}")
        store = _Store(plan, out_path, man, keep, percentiles, rel_accuracy, bar)
        todo = [k for k in range(plan.n_chunks) if k not in done]
        todo = _compute_first(fn, batched, space, plan, pool, devices, store, todo)
        if pool is None:
            _compute_local(fn, batched, space, plan, devices, store, todo)
        else:
            _compute_executor(fn, batched, space, plan, pool, max_in_flight, store, todo)
        if bar is not None:
            bar.close()
        reductions, outputs = _reduce(store, plan, percentiles, rel_accuracy)
    finally:
        if lock is not None:
            lock.release()
    return SweepResult(
        reductions=reductions,
        names=list(store.names),
        n=plan.n,
        chunk=chunk,
        n_chunks=plan.n_chunks,
        computed=sorted(store.computed),
        out_dir=out_path,
        outputs=outputs,
        recomputed=sorted(bad),
    )

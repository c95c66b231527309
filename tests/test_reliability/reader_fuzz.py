"""Damaged copies of the repo's data files (jaxkin/data/) and how the readers answer them.

Damage: an empty file, a truncation at a random byte, 1-8 random bytes flipped (anywhere, or in
the first 512 bytes where the C3D header and parameters are), a zeroed block. A reader must
return (a flip inside a number can give another valid file) or raise ``ValueError`` /
``FileNotFoundError`` whose message names the file, within a time limit per example (SIGALRM);
any other exception, a message without the file name, or a timeout is a failure.

Used by ``test_reader_fuzz.py`` and ``experiments/reliability.py``.
"""

from __future__ import annotations

import collections
import shutil
import signal
import tempfile
import warnings
from pathlib import Path

import numpy as np

from jaxkin import data_paths
from jaxkin.io import read_c3d, read_isb_benchmark, read_winter_filtered, read_winter_table_a1

TIME_LIMIT_S = 10.0
DAMAGE = ("empty", "truncate", "flip", "flip_header", "zero_block")

_C3D = "gait_c3d_samples"
_ISB = "isb_invdyn_benchmark_vandenbogert"
_WIN = "winter_appendix_a"


def targets() -> dict:
    """name -> (source file, reader of the damaged copy's path, name the error must contain)."""
    ext = data_paths.external_dir
    out = {}
    for f in ("bmc_Gait.c3d", "c3dorg_sample03_gait-raw.c3d", "c3dorg_sample03_gait-pig.c3d"):
        out[f"c3d:{f}"] = (ext(_C3D, f), lambda p: read_c3d(p, length_points=False))
    out["winter:table_a1"] = (ext(_WIN, "WinterTableA1.txt"), read_winter_table_a1)
    out["winter:filtered"] = (
        ext(_WIN, "wn35b_filtered_markers_unverified.txt"),
        read_winter_filtered,
    )
    for f in ("all.kin", "all.frc", "all.mom", "all.fmg"):
        out[f"isb:{f}"] = (ext(_ISB, f), lambda p: read_isb_benchmark(p.parent))
    return out


def damage(data: bytes, kind: str, rng: np.random.Generator) -> bytes:
    b = bytearray(data)
    if kind == "empty":
        return b""
    if kind == "truncate":
        return bytes(b[: int(rng.integers(0, len(b)))])
    if kind in ("flip", "flip_header"):
        hi = min(512, len(b)) if kind == "flip_header" else len(b)
        for i in rng.integers(0, hi, size=int(rng.integers(1, 9))):
            b[i] ^= 1 << int(rng.integers(0, 8))
        return bytes(b)
    if kind == "zero_block":
        i = int(rng.integers(0, len(b)))
        j = min(len(b), i + int(rng.integers(1, 2048)))
        b[i:j] = bytes(j - i)
        return bytes(b)
    raise ValueError(f"unknown damage {kind!r}")


class _Timeout(BaseException):
    """Raised by SIGALRM: a BaseException, so a reader's ``except Exception`` cannot hide it."""


def _alarm(signum, frame):
    raise _Timeout


def try_one(reader, path: Path, limit_s: float = TIME_LIMIT_S) -> str:
    """The outcome of ``reader(path)``: "returned", "ValueError naming the file",
    "FileNotFoundError naming the file", or "FAIL ..."."""
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, limit_s)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader(path)
        return "returned"
    except _Timeout:
        return f"FAIL timeout (> {limit_s} s)"
    except (ValueError, FileNotFoundError) as e:
        if path.name in str(e) or str(path.parent) in str(e):
            return f"{type(e).__name__} naming the file"
        return f"FAIL {type(e).__name__} not naming {path.name}: {e}"
    except Exception as e:  # noqa: BLE001 - every other class is a failure
        return f"FAIL {type(e).__name__}: {e}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _copy_target(name, src: Path, work: Path) -> Path:
    """A fresh folder holding the file (and, for ISB, its three siblings); the file's copy."""
    d = Path(tempfile.mkdtemp(dir=work))
    if name.startswith("isb:"):
        for f in src.parent.glob("all.*"):
            shutil.copyfile(f, d / f.name)
    return d / src.name


def campaign(n_per_target: int, seed: int = 0, work=None) -> dict:
    """``n_per_target`` damaged copies of each target (cycling through the damage kinds)."""
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(work or tmp)
        outcomes, failures, tried = collections.Counter(), [], 0
        for name, (src, reader) in targets().items():
            data = src.read_bytes()
            for i in range(n_per_target):
                kind = DAMAGE[i % len(DAMAGE)]
                path = _copy_target(name, src, work)
                path.write_bytes(damage(data, kind, rng))
                out = try_one(reader, path)
                tried += 1
                outcomes["FAIL" if out.startswith("FAIL") else out] += 1
                if out.startswith("FAIL"):
                    failures.append(f"{name} {kind} #{i}: {out}")
                shutil.rmtree(path.parent)
    return {
        "files": len(targets()),
        "damaged_inputs": tried,
        "outcomes": dict(outcomes),
        "failures": failures,
    }

"""Reliability figures: sweeps under faults, bad input on the public API, damaged data files.

``python -m experiments.reliability [--kills N] [--examples M] [--seed S]`` prints

- **sweeps**: kill points survived (a child sweep killed with SIGKILL at N moments: during a chunk
  write, between a chunk write and its manifest update, during the manifest write, a torn chunk
  file, and random times), chunks recomputed (damaged or unrecorded files found on resume), and
  results lost (chunks whose bytes differ from an uninterrupted run: must be 0);
- **fuzzing**: functions covered by the fuzz table of ``tests/test_reliability/fuzz_table.py``,
  inputs tried, and the outcome by class (finite result, ``ValueError`` naming the argument, a
  documented flag; anything else is a failure and is listed);
- **readers**: damaged copies of the repo's C3D, ISB and Winter files tried, and how each was
  answered.

The kill harness is also used by ``tests/test_reliability/test_sweep_faults.py``. A child is
``python -m experiments.reliability child OUT_DIR MODE N`` (see :func:`child_main`).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# the child sweep: 24 chunks of 100 points of a small jitted loop (about 20 ms a chunk)
N_POINTS = 2400
CHUNK = 100
LOOP = 4000
# deterministic kill modes of the child (N: the N-th write of that kind in the child)
MODES = ("chunk-write", "between", "manifest-write", "torn")


def sweep_kernel(p):
    """The child's pure function of one grid point: a fixed-point loop and two closed forms."""
    import jax
    import jax.numpy as jnp

    x = p["x"]
    y = jax.lax.fori_loop(0, LOOP, lambda i, v: 0.9 * jnp.sin(v) + 1e-3 * x, x)
    return {"y": y, "v": jnp.stack([x * x, jnp.cos(x)])}


def sweep_space():
    from jaxkin import sweep

    return sweep.Grid(x=np.linspace(-2.0, 2.0, N_POINTS))


def run_sweep(out_dir, **kw):
    """The child's sweep (one device, no bar, a fixed name) in ``out_dir``."""
    import jax

    from jaxkin import sweep

    return sweep.run(
        sweep_kernel,
        sweep_space(),
        chunk=CHUNK,
        out_dir=out_dir,
        progress=False,
        name="reliability_kernel",
        devices=jax.local_devices()[:1],
        **kw,
    )


def child_main(argv) -> int:
    """``child OUT_DIR MODE N``: run the sweep, killing this process with SIGKILL at a write.

    Modes: ``run`` (no kill; the parent may kill it at a random moment), ``chunk-write`` (half
    of the N-th chunk's temporary file written), ``between`` (the N-th chunk file in place, its
    manifest update not done), ``manifest-write`` (half of the N-th manifest's temporary file),
    ``torn`` (half of the N-th chunk written straight over its final name, as a crash of a
    non-atomic file system would leave it).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxkin import sweep

    out, mode, n = argv[0], argv[1], int(argv[2]) if len(argv) > 2 else 0
    orig = sweep._write_bytes_atomic
    calls = {"chunk": 0, "manifest": 0}

    def kill():
        os.kill(os.getpid(), signal.SIGKILL)

    def patched(path, data):
        kind = "manifest" if path.name == sweep.MANIFEST else "chunk"
        calls[kind] += 1
        hit = calls[kind] == n
        if hit and mode == f"{kind}-write":
            with open(path.with_name(path.name + sweep._TMP), "wb") as fh:
                fh.write(data[: len(data) // 2])
            kill()
        if hit and kind == "chunk" and mode == "torn":
            with open(path, "wb") as fh:
                fh.write(data[: len(data) // 2])
            kill()
        orig(path, data)
        if hit and kind == "chunk" and mode == "between":
            kill()

    sweep._write_bytes_atomic = patched
    print("start", flush=True)
    res = run_sweep(out)
    print(json.dumps({"computed": res.computed, "recomputed": res.recomputed}), flush=True)
    return 0


def _spawn(out_dir, mode, n):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(
        [sys.executable, "-m", "experiments.reliability", "child", str(out_dir), mode, str(n)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=env,
    )


def _chunk_bytes(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("chunk_*.npz"))}


def _finished(folder: Path) -> bool:
    try:
        man = json.loads((folder / "manifest.json").read_text())
        return len(man.get("chunks", {})) == man["spec"]["n_chunks"]
    except (OSError, ValueError, KeyError):
        return False


def _remaining_fraction(folder: Path) -> float:
    """The fraction of the sweep's chunks not yet recorded in ``folder`` (1.0 when unknown)."""
    try:
        man = json.loads((folder / "manifest.json").read_text())
        return 1.0 - len(man.get("chunks", {})) / man["spec"]["n_chunks"]
    except (OSError, ValueError, KeyError, ZeroDivisionError):
        return 1.0


def pending_damage(folder: Path) -> int:
    """Chunk files in ``folder`` that the next run will recompute (unrecorded or not matching
    their checksum in the manifest)."""
    import hashlib

    try:
        sums = json.loads((folder / "manifest.json").read_text()).get("chunks", {})
    except (OSError, ValueError):
        sums = {}
    bad = 0
    for p in folder.glob("chunk_*.npz"):
        k = str(int(p.stem.split("_")[1]))
        if sums.get(k) != hashlib.sha256(p.read_bytes()).hexdigest():
            bad += 1
    return bad


def kill_campaign(work, plan, ref_dir=None, seed=0, timeout_s=120.0) -> dict:
    """Kill child sweeps following ``plan``, resuming each folder until its sweep is complete.

    A *round* is one folder: children are started and killed in it one after the other (each
    resumes what the previous left), until a child finishes or the sweep is complete; then this
    process resumes it once more (recomputing what the last kill left damaged) and, with
    ``ref_dir``, compares its chunk files with the uninterrupted run's. The next kill starts a
    new round.

    Args:
        work: an empty folder; round r uses ``work/round_<r>``.
        plan: a list of (mode, n): a deterministic kill mode of :func:`child_main` with its N,
            or ("random", 0): the parent kills a ``run`` child after a random delay after its
            ``start`` line: uniform in 0 to the longest sweep time of a child seen so far (1 s
            at first), times the fraction of the sweep the folder still lacks (a resumed child
            has less to do), halved on each retry. Every entry is retried (at most 6 times)
            until its kill hits a running child, so the kill count is ``len(plan)`` unless a
            child keeps finishing (then a test asserting ``len(plan)`` kills fails, as it should).
        ref_dir: the uninterrupted run's folder (None: no comparison).
        seed: for the random delays.
        timeout_s: per child (a hang raises).
    Returns:
        {"kills", "finished_early" (children that finished before their kill), "rounds",
        "recomputed" (chunks recomputed over all resumes), "lost" (chunk files differing from
        the reference, over all rounds), "result" (the last round's SweepResult), "folders"}.
    """
    work = Path(work)
    rng = np.random.default_rng(seed)
    tally = {"kills": 0, "finished_early": 0, "rounds": 0, "recomputed": 0, "lost": 0}
    folders, span, result = [], 1.0, None

    def close_round(folder):
        nonlocal result
        tally["recomputed"] += pending_damage(folder)
        result = run_sweep(folder)
        tally["rounds"] += 1
        if ref_dir is not None:
            tally["lost"] += compare_with_reference(folder, ref_dir)

    folder = None
    for mode, n in plan:
        for attempt in range(6):
            if folder is None:
                folder = work / f"round_{len(folders):03d}"
                folders.append(folder)
            if folder.exists():
                tally["recomputed"] += pending_damage(folder)  # what this child will redo
            scale = max(_remaining_fraction(folder), 0.05) * 0.5**attempt
            child = _spawn(folder, "run" if mode == "random" else mode, n)
            line = child.stdout.readline()  # "start" (or "" if it died while starting)
            t0 = time.monotonic()
            if mode == "random" and line.startswith("start"):
                time.sleep(float(rng.uniform(0.0, span)) * scale)
                child.send_signal(signal.SIGKILL)
            try:
                rest, err = child.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                child.kill()
                child.communicate()
                raise RuntimeError(f"child sweep ({mode}, {n}) hung for {timeout_s} s") from None
            killed = child.returncode == -signal.SIGKILL
            if killed:
                tally["kills"] += 1
            elif child.returncode == 0:
                tally["finished_early"] += 1
                span = max(span, time.monotonic() - t0)
            else:
                raise RuntimeError(f"child sweep ({mode}, {n}) failed ({child.returncode}):\n{err}")
            if not killed or _finished(folder):
                close_round(folder)
                folder = None
            if killed:
                break
    if folder is not None:
        close_round(folder)
    return {**tally, "result": result, "folders": folders}


def compare_with_reference(folder, ref_folder) -> int:
    """Chunks of ``folder`` whose bytes differ from (or are missing in) ``ref_folder``."""
    a, b = _chunk_bytes(Path(folder)), _chunk_bytes(Path(ref_folder))
    return sum(1 for k in b if a.get(k) != b[k]) + sum(1 for k in a if k not in b)


def default_plan(n_kills: int, seed: int = 0) -> list:
    """``n_kills`` kill points: every deterministic mode at a few write counts, then random."""
    rng = np.random.default_rng(seed)
    plan = []
    det = max(4, n_kills * 2 // 5)
    for i in range(det):
        plan.append((MODES[i % len(MODES)], int(rng.integers(1, 6))))
    plan += [("random", 0)] * (n_kills - det)
    return plan


def sweep_figures(n_kills: int, seed: int, work: Path) -> dict:
    """A kill campaign of ``n_kills`` kill points, then damaged chunks, against a reference."""
    from jaxkin import sweep

    ref_dir, dir_ = work / "reference", work / "killed"
    ref = run_sweep(ref_dir)
    t0 = time.perf_counter()
    got = kill_campaign(dir_, default_plan(n_kills, seed), ref_dir=ref_dir, seed=seed)
    same = all(
        np.array_equal(got["result"].reductions[nm][k], v, equal_nan=True)
        for nm in ref.names
        for k, v in ref.reductions[nm].items()
    )
    # damage: a truncated, a bit-flipped and a deleted chunk file of a finished sweep
    dmg = work / "damaged"
    run_sweep(dmg)
    c = [sweep._chunk_path(dmg, k) for k in (3, 11, 17)]
    c[0].write_bytes(c[0].read_bytes()[:-64])
    b = bytearray(c[1].read_bytes())
    b[len(b) // 2] ^= 0x10
    c[1].write_bytes(bytes(b))
    c[2].unlink()
    res = run_sweep(dmg)
    lost = got["lost"] + compare_with_reference(dmg, ref_dir) + (0 if same else 1)
    return {
        "kill_points": got["kills"],
        "rounds": got["rounds"],
        "children_finished_before_kill": got["finished_early"],
        "chunks_recomputed_after_kills": got["recomputed"],
        "damaged_chunks_detected": len(res.computed),
        "of_them_present_but_corrupt": len(res.recomputed),
        "chunks_recomputed_after_damage": len(res.computed),
        "chunks_per_sweep": ref.n_chunks,
        "results_lost": lost,
        "reductions_bit_identical": same,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "child":
        return child_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m experiments.reliability", description=__doc__)
    ap.add_argument("--kills", type=int, default=20, help="kill points of the sweep campaign")
    ap.add_argument(
        "--examples",
        type=int,
        default=None,
        help="mutations per fuzzed function (default: all); damaged copies per data file: 2x",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = ap.parse_args(argv)
    import tempfile

    import jax

    jax.config.update("jax_enable_x64", True)
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        figures["sweep"] = sweep_figures(args.kills, args.seed, Path(tmp))
    _print_section("sweeps under SIGKILL", figures["sweep"])
    sys.path.insert(0, str(ROOT / "tests"))
    from test_reliability import config_fuzz, fuzz_table, reader_fuzz  # noqa: E402

    figures["fuzz"] = fuzz_table.campaign(args.examples, args.seed)
    _print_section("public API fuzzing (fuzz_table.py)", _brief(figures["fuzz"]))
    known = fuzz_table.KNOWN_FAILURES
    new = [f for f in figures["fuzz"]["failures"] if f.split(": FAIL")[0] not in known]
    print(f"  known failures (tests/test_reliability/known_failures.py): {len(known)}")
    figures["fuzz"]["new_failures"] = new
    with tempfile.TemporaryDirectory() as tmp:
        figures["configs"] = config_fuzz.campaign(Path(tmp))
    _print_section("study configs, mutated (config_fuzz.py)", _brief(figures["configs"]))
    figures["readers"] = reader_fuzz.campaign(2 * (args.examples or 10), args.seed)
    _print_section("readers on damaged files (reader_fuzz.py)", _brief(figures["readers"]))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        buf = io.StringIO()
        json.dump(figures, buf, indent=1, default=str)
        args.out.write_text(buf.getvalue())
    bad = figures["sweep"]["results_lost"] + len(new) + len(figures["readers"]["failures"])
    print(
        f"\nresults lost: {figures['sweep']['results_lost']}; new failures: {bad}; "
        f"known (core files, reported): {len(figures['fuzz']['failures']) - len(new)}; "
        f"config findings (other studies' validate()): {len(figures['configs']['failures'])}"
    )
    return 1 if bad else 0


def _brief(fig: dict) -> dict:
    out = {k: v for k, v in fig.items() if k != "failures"}
    out["failures"] = len(fig["failures"])
    for f in fig["failures"][:10]:
        print("  FAIL", f)
    return out


def _print_section(title, fig: dict):
    print(f"\n== {title}")
    for k, v in fig.items():
        print(f"  {k}: {v}")


if __name__ == "__main__":
    raise SystemExit(main())

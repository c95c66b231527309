"""jaxkin.sweep under faults: SIGKILL at chosen and random moments, damaged chunk files, a full
disk, a second sweep on the same folder, a Dask worker killed mid-sweep.

The child sweeps and the kill harness are in ``experiments/reliability.py`` (24 chunks of a small
jitted loop); "bit-identical" compares the chunk files' bytes and every reduction with an
uninterrupted run in this process.
"""

import errno
import fcntl
import json
import os
import signal
import time

import jax
import numpy as np
import pytest

from experiments import reliability as rel
from jaxkin import sweep


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the child's sweep (its folder and result)."""
    d = tmp_path_factory.mktemp("reference")
    return d, rel.run_sweep(d)


def _assert_identical(folder, ref):
    ref_dir, ref_res = ref
    assert rel.compare_with_reference(folder, ref_dir) == 0  # results lost
    res = rel.run_sweep(folder)  # a finished sweep: nothing to do, same reductions
    assert res.computed == []
    for nm in ref_res.names:
        for k, v in ref_res.reductions[nm].items():
            np.testing.assert_array_equal(res.reductions[nm][k], v)
    assert not list(folder.glob("*.tmp"))


def test_sigkill_during_chunk_write_and_before_manifest_update(tmp_path, reference):
    # child 1: SIGKILL with half of chunk 3's temporary file written (chunks 0-2 finished);
    # child 2 resumes at chunk 3 and is killed after chunk 4's file is in place but before its
    # checksum is in the manifest; the final resume must recompute chunk 4, nothing else
    got = rel.kill_campaign(tmp_path, [("chunk-write", 4), ("between", 2)], ref_dir=reference[0])
    assert got["kills"] == 2 and got["finished_early"] == 0 and got["rounds"] == 1
    assert got["result"].recomputed == [4]
    assert got["result"].computed == list(range(4, rel.N_POINTS // rel.CHUNK))
    assert got["lost"] == 0
    _assert_identical(got["folders"][0], reference)


def test_damaged_chunks_are_detected_and_recomputed(tmp_path, reference):
    rel.run_sweep(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.glob("chunk_*.npz")}
    c3, c5, c7 = (sweep._chunk_path(tmp_path, k) for k in (3, 5, 7))
    c3.write_bytes(c3.read_bytes()[:-100])  # truncated
    b = bytearray(c5.read_bytes())
    b[len(b) // 2] ^= 0x01  # one bit flipped inside the data
    c5.write_bytes(bytes(b))
    c7.unlink()  # missing
    with pytest.raises(ValueError, match="chunk_000003.npz is missing or damaged"):
        sweep.load_outputs(tmp_path)
    res = rel.run_sweep(tmp_path)
    assert res.computed == [3, 5, 7] and res.recomputed == [3, 5]
    after = {p.name: p.read_bytes() for p in tmp_path.glob("chunk_*.npz")}
    assert after == before
    _assert_identical(tmp_path, reference)


class _FullDisk:
    """A file whose writes store half the data, then raise ENOSPC (a disk filling up)."""

    def __init__(self, path, mode):
        self.fh = open(path, mode)

    def write(self, data):
        self.fh.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fh.close()


@pytest.mark.parametrize("target", ["chunk", "manifest"])
def test_disk_full_stops_with_clear_error_and_keeps_finished_chunks(tmp_path, target, monkeypatch):
    calls = {"n": 0}

    def fake_open(path, mode="r", *a, **k):
        kind = "manifest" if path.name.startswith(sweep.MANIFEST) else "chunk"
        if kind == target and "w" in mode:
            calls["n"] += 1
            if calls["n"] == 4:
                return _FullDisk(path, mode)
        return open(path, mode, *a, **k)

    monkeypatch.setattr(sweep, "open", fake_open, raising=False)
    with pytest.raises(OSError, match=r"could not write chunk \d+ .*No space left on device") as e:
        rel.run_sweep(tmp_path)
    assert e.value.errno == errno.ENOSPC
    assert "finished chunks" in str(e.value) and "rerun" in str(e.value)
    monkeypatch.undo()
    assert not list(tmp_path.glob("*.tmp"))  # the half-written file is gone
    man = json.loads((tmp_path / sweep.MANIFEST).read_text())
    kept = sorted(int(k) for k in man["chunks"])
    # chunk 3 failed to write (chunk), or chunk 2's manifest update failed (the 4th manifest
    # write: setup + chunks 0, 1, 2); every recorded chunk verifies
    assert kept == ([0, 1, 2] if target == "chunk" else [0, 1])
    res = rel.run_sweep(tmp_path)  # the lock was released; the resume starts after them
    assert res.computed[0] == kept[-1] + 1
    assert res.recomputed == ([] if target == "chunk" else [2])


def test_second_sweep_on_the_same_folder_is_refused(tmp_path):
    (tmp_path / sweep.LOCK).write_text("12345")
    with open(tmp_path / sweep.LOCK, "a+") as fh:  # another sweep holds the folder
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(sweep.SweepLockedError, match="in use by another sweep.*pid 12345"):
            rel.run_sweep(tmp_path)
        assert not list(tmp_path.glob("chunk_*"))  # refused before writing anything
    res = rel.run_sweep(tmp_path)  # released: runs
    assert len(res.computed) == res.n_chunks


def test_manifest_without_checksums_is_adopted_and_bad_manifest_named(tmp_path, reference):
    rel.run_sweep(tmp_path)
    mp = tmp_path / sweep.MANIFEST
    man = json.loads(mp.read_text())
    del man["chunks"]  # as written before checksums
    mp.write_text(json.dumps(man))
    c2 = sweep._chunk_path(tmp_path, 2)
    c2.write_bytes(c2.read_bytes()[:200])
    res = rel.run_sweep(tmp_path)
    assert res.computed == [2] and res.recomputed == [2]
    _assert_identical(tmp_path, reference)
    mp.write_text(mp.read_text()[:40])
    with pytest.raises(ValueError, match="manifest.json is damaged"):
        rel.run_sweep(tmp_path)


@pytest.mark.slow
def test_sigkill_at_twenty_kill_points(tmp_path, reference):
    # 8 deterministic kill points (every mode, several write counts) and 12 random moments,
    # in rounds (a folder is resumed after each kill until its sweep completes)
    got = rel.kill_campaign(tmp_path, rel.default_plan(20, seed=7), ref_dir=reference[0], seed=7)
    assert got["kills"] >= 20, got
    assert got["lost"] == 0
    for folder in got["folders"]:
        _assert_identical(folder, reference)


@pytest.mark.slow
def test_live_sweep_holds_the_lock(tmp_path):
    child = rel._spawn(tmp_path, "run", 0)
    try:
        assert child.stdout.readline().startswith("start")
        t0, lock = time.monotonic(), tmp_path / sweep.LOCK
        while not (lock.exists() and lock.read_text() == str(child.pid)):
            assert time.monotonic() - t0 < 60, "the child never took the lock"
            time.sleep(0.01)
        with pytest.raises(sweep.SweepLockedError, match=f"pid {child.pid}"):
            rel.run_sweep(tmp_path)
    finally:
        child.send_signal(signal.SIGKILL)
        child.communicate()


class _KillingExecutor:
    """A Dask executor that SIGKILLs one worker process at the ``at``-th submission."""

    def __init__(self, client, at):
        self.client, self.pool, self.at, self.n = client, client.get_executor(), at, 0

    def submit(self, *args, **kw):
        self.n += 1
        if self.n == self.at:
            pid = next(iter(self.client.run(os.getpid).values()))
            os.kill(pid, signal.SIGKILL)
        return self.pool.submit(*args, **kw)


@pytest.mark.slow
def test_dask_worker_killed_mid_sweep_gives_identical_result(tmp_path, reference, monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setenv("JAX_ENABLE_X64", "1")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        res = sweep.run(
            rel.sweep_kernel,
            rel.sweep_space(),
            chunk=rel.CHUNK,
            out_dir=tmp_path,
            progress=False,
            name="reliability_kernel",
            executor=_KillingExecutor(client, at=6),
            max_in_flight=4,
        )
    assert len(res.computed) == res.n_chunks
    _assert_identical(tmp_path, reference)
    assert jax.local_devices()  # the driver process is unharmed

"""jaxkin.sweep: chunked evaluation, streamed reductions, resume after a crash, executors, Dask."""

import concurrent.futures as cf
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxkin import sweep

# float64 sums of the same numbers in a different order (chunk partials vs one np.mean)
TOL_MEAN_REL = 1e-12
# the sketch's relative accuracy (default rel_accuracy), plus float64 round-off of the log
SKETCH_REL = 1e-3 * (1 + 1e-9)


def _fn(p):
    """A small pure function of a grid point: two outputs, one vector-valued."""
    x, y = p["x"], p["y"]
    return {"r": jnp.sqrt(x * x + y * y), "v": jnp.stack([jnp.sin(x) * y, jnp.cos(y) + x])}


def _grid():
    return sweep.Grid(x=np.linspace(-1.0, 2.0, 37), y=np.linspace(0.0, 1.0, 29))


def _direct(space):
    pts = space.points(0, space.size)
    return jax.tree_util.tree_map(np.asarray, jax.vmap(_fn)(pts))


def test_grid_outputs_and_reductions_match_numpy():
    space = _grid()
    res = sweep.run(_fn, space, chunk=100, progress=False)
    ref = _direct(space)
    assert res.n_chunks == 11 and res.n == 37 * 29
    np.testing.assert_allclose(res.outputs["r"], ref["r"], rtol=1e-15, atol=0)
    np.testing.assert_allclose(res.outputs["v"], ref["v"], rtol=1e-15, atol=0)
    for nm, key in (("r", "r"), ("v", "v")):
        red = res.reductions[key if key in res.reductions else nm]
        x = ref[nm]
        np.testing.assert_array_equal(red["min"], x.min(axis=0))
        np.testing.assert_array_equal(red["max"], x.max(axis=0))
        np.testing.assert_allclose(red["mean"], x.mean(axis=0), rtol=TOL_MEAN_REL)
        assert np.all(red["count"] == x.shape[0])
    # percentiles from the sketch: within rel_accuracy of the order statistic of rank
    # round(p/100 (n - 1)) (numpy's "nearest" method)
    for nm in ("r", "v"):
        for pc in (1, 5, 50, 95, 99):
            exact = np.percentile(ref[nm], pc, axis=0, method="nearest")
            got = res.reductions[nm][f"p{pc}"]
            np.testing.assert_allclose(got, exact, rtol=SKETCH_REL, atol=0)


def test_percentiles_of_signed_values_zeros_and_nans():
    rng = np.random.default_rng(5)
    vals = np.concatenate([rng.normal(size=3000) * 10.0 ** rng.uniform(-6, 6, 3000), np.zeros(50)])
    data = np.concatenate([vals, np.full(40, np.nan), [np.inf]])
    res = sweep.run(
        lambda p: p["a"],
        sweep.Points({"a": data}),
        chunk=333,
        progress=False,
        percentiles=(0, 10, 50, 90, 100),
    )
    red = res.reductions["out"]
    assert red["count"] == vals.size
    assert red["min"] == vals.min() and red["max"] == vals.max()
    for pc in (0, 10, 50, 90, 100):
        exact = np.percentile(vals, pc, method="nearest")
        assert abs(red[f"p{pc}"] - exact) <= SKETCH_REL * abs(exact), pc


def test_sample_is_independent_of_chunking_and_order():
    def draw(rng, n):
        return {"q": rng.normal(size=(n, 3))}

    s = sweep.Sample(1000, draw, seed=3, block=128)
    whole = s.points(0, 1000)["q"]
    parts = np.concatenate([s.points(a, min(1000, a + 77))["q"] for a in range(0, 1000, 77)])
    np.testing.assert_array_equal(whole, parts)
    np.testing.assert_array_equal(s.points(500, 600)["q"], whole[500:600])
    assert not np.allclose(whole[:128], whole[128:256])


def test_product_space_pairs_every_point():
    a = sweep.Points({"q": np.arange(4.0)})
    b = sweep.Grid(L=np.array([10.0, 20.0, 30.0]))
    prod = sweep.Product(a, b)
    pa, pb = prod.points(0, prod.size)
    np.testing.assert_array_equal(pa["q"], np.repeat(np.arange(4.0), 3))
    np.testing.assert_array_equal(pb["L"], np.tile([10.0, 20.0, 30.0], 4))
    res = sweep.run(lambda p: p[0]["q"] * p[1]["L"], prod, chunk=5, progress=False)
    np.testing.assert_array_equal(res.outputs, pa["q"] * pb["L"])


class _Boom(RuntimeError):
    pass


def _crashing(kill_at):
    """_fn, but raising from inside the compiled function when it sees point index kill_at."""

    def cb(i):
        if np.any(np.asarray(i) == kill_at):
            raise _Boom(f"killed at point {kill_at}")
        return np.zeros(np.shape(i), np.float64)

    def f(p):
        z = jax.pure_callback(
            cb, jax.ShapeDtypeStruct((), jnp.float64), p["i"], vmap_method="expand_dims"
        )
        out = _fn(p)
        return {"r": out["r"] + z, "v": out["v"]}

    f.__qualname__ = "crashing_fn"
    return f


def _files(d):
    return {p.name: p.read_bytes() for p in sorted(d.glob("chunk_*.npz"))}


def test_killed_sweep_resumes_bit_identical(tmp_path):
    g = _grid()
    space = sweep.Points({**g.points(0, g.size), "i": np.arange(g.size)})
    chunk = 100
    # one device: a callback that raises on one of several host devices leaves the others
    # waiting in XLA's collectives (an abort, not an exception)
    one = {"devices": jax.local_devices()[:1]}
    ref = sweep.run(
        _crashing(-1), space, chunk=chunk, out_dir=tmp_path / "ref", progress=False, **one
    )
    kill_chunk = 6
    crash_dir = tmp_path / "crash"
    with pytest.raises(Exception, match="killed at point"):
        sweep.run(
            _crashing(kill_chunk * chunk + 3),
            space,
            chunk=chunk,
            out_dir=crash_dir,
            progress=False,
            **one,
        )
    on_disk = sorted(int(p.stem.split("_")[1]) for p in crash_dir.glob("chunk_*.npz"))
    assert on_disk == list(range(kill_chunk)), on_disk  # everything before the crash, nothing after
    assert not list(crash_dir.glob("*.tmp*"))  # no half-written file
    res = sweep.run(_crashing(-1), space, chunk=chunk, out_dir=crash_dir, progress=False, **one)
    assert res.computed == list(range(kill_chunk, ref.n_chunks))  # nothing redone
    assert _files(crash_dir) == _files(tmp_path / "ref")  # bit-identical chunk files
    for nm in ref.names:
        for k, v in ref.reductions[nm].items():
            np.testing.assert_array_equal(res.reductions[nm][k], v)
    out = sweep.load_outputs(crash_dir)
    np.testing.assert_allclose(out["r"], _direct(g)["r"], rtol=1e-15, atol=0)  # other program
    # a finished sweep rerun computes nothing; a different sweep in the same folder is refused
    again = sweep.run(_crashing(-1), space, chunk=chunk, out_dir=crash_dir, progress=False, **one)
    assert again.computed == []
    with pytest.raises(ValueError, match="different sweep"):
        sweep.run(_crashing(-1), space, chunk=50, out_dir=crash_dir, progress=False, **one)
    man = json.loads((crash_dir / "manifest.json").read_text())
    assert man["spec"]["n_chunks"] == ref.n_chunks


def test_reductions_only_keep_false(tmp_path):
    res = sweep.run(_fn, _grid(), chunk=128, out_dir=tmp_path, keep=False, progress=False)
    with np.load(tmp_path / "chunk_000000.npz") as z:
        assert not any(k.startswith("out/") for k in z.files)
    ref = _direct(_grid())
    np.testing.assert_array_equal(res.reductions["v"]["max"], ref["v"].max(axis=0))


def test_thread_executor_equals_local():
    space = _grid()
    local = sweep.run(_fn, space, chunk=90, progress=False)
    with cf.ThreadPoolExecutor(2) as ex:
        threaded = sweep.run(_fn, space, chunk=90, executor=ex, progress=False)
    jax.tree_util.tree_map(np.testing.assert_array_equal, local.outputs, threaded.outputs)
    jax.tree_util.tree_map(np.testing.assert_array_equal, local.reductions, threaded.reductions)


def test_dask_local_cluster_equals_local(tmp_path):
    distributed = pytest.importorskip("distributed")
    space = _grid()
    local = sweep.run(_fn, space, chunk=150, out_dir=tmp_path / "local", progress=False)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        dist = sweep.run(
            _fn, space, chunk=150, out_dir=tmp_path / "dask", executor=client, progress=False
        )
    assert _files(tmp_path / "local") == _files(tmp_path / "dask")
    for nm in local.names:
        for k, v in local.reductions[nm].items():
            np.testing.assert_array_equal(dist.reductions[nm][k], v)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="chunk"):
        sweep.run(_fn, _grid(), chunk=0)
    with pytest.raises(ValueError, match="axis 'x'"):
        sweep.Grid(x=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="percentiles"):
        sweep.run(_fn, _grid(), percentiles=(101,))

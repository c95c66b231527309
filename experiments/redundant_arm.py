"""Study ``redundant_arm``: capability maps, singular set, sizing and beyond (spec 10, E1-E7).

Lee, Yi and Kwak (1995), anthropomorphic 2-DOF arm modules with redundant linear actuation, with
the ASSUMED actuator geometry of the spec (section 2.3; the source's Fig. 4 is not available):

- E1 index maps (load, velocity, acceleration) over the joint-space grid and the hand position for
  the serial arm (three capacity readings), the bi-articular arm and the two redundant arms; maps of
  the limiting actuator; the bi-articular singular curve overlaid.
- E2 statistics, pairwise comparisons, radial trend.
- E3 the singular set of the bi-articular arm (root finding of det G_q^A along theta1).
- E4 actuator sizing of the redundant4 arm (gravity, 100 N, 1 m/s paper/tight, 2 m/s^2), weighted
  and with a reduced elbow range.
- E5 sensitivity to lever scale and leg masses.
- E6 (beyond) gradients of the worst-case capabilities w.r.t. the attachment geometry and a small
  optax optimisation under lever-sign and length-ratio constraints.
- E7 (beyond) exact load capacity from the zonogon of actuator forces vs the min-norm index.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np

from experiments.runner import figure, progress, study, write_csv

VARIANT_KEYS = (
    "serial_equivalent_lever",
    "serial_literal",
    "serial_linear",
    "biarticular",
    "redundant2",
    "redundant4",
)
INDEX_KEYS = ("load", "vel", "acc")
CRITERIA = ("gravity", "load", "vel_paper", "vel_tight", "acc")
SPEC_TORQUE_LIMITS_NM = (13500.0, 7500.0)  # spec 2.4: equivalent-lever shoulder / elbow limits


@dataclasses.dataclass(frozen=True)
class Config:
    """Every knob of the study (SI units; degrees only here, named *_deg)."""

    step_deg: float = 1.0  # grid step of maps and sizing (spec 8)
    theta1_deg: tuple[float, float] = (-45.0, 90.0)
    theta2_deg: tuple[float, float] = (30.0, 150.0)
    F_req: float = 100.0  # N
    V_req: float = 1.0  # m/s
    A_req: float = 2.0  # m/s^2
    weights: tuple[float, ...] = (1.0, 2.0, 4.0)  # W_A = diag(1, 1, 1, 1, w, w)
    elbow_min_alt_deg: float = 45.0
    singular_step_deg: float = 5.0  # theta2 spacing of the E3 root search
    singular_fine_deg: float = 0.1  # theta1 bracketing step of the E3 root search
    sensitivity_scales: tuple[float, ...] = (0.8, 1.2)
    sensitivity_step_deg: float = 3.0
    sensitivity_leg_masses: bool = True  # E5 with leg masses (a second set of compilations)
    leg_m_c: float = 20.0
    leg_I_c: float = 0.5
    leg_s_c: float = 0.25
    leg_m_r: float = 10.0
    leg_I_r: float = 0.25
    leg_s_r: float = 0.25
    e6_step_deg: float = 15.0
    e6_temperature: float = 0.01  # smooth-min temperature of the objective, relative units
    e6_lever_temperature_m: float = 0.001  # smooth max of the lever-sign constraints over the grid
    e6_length_temperature_m: float = 0.001  # smooth max / min of the lengths over the grid
    e6_max_shift: float = 0.15  # m, largest move of an attachment coordinate (the box)
    e6_length_ratio: float = 2.6  # max(l)/min(l) allowed per actuator over the grid
    e6_feas_tol: float = 1e-3  # relative tolerance of the exact length-ratio and shift checks
    # E6 optimisation: the augmented Lagrangian (jaxkin.optimize.augmented_lagrangian) from
    # e6_starts starts at once under vmap (start 0 the source's geometry, the others uniform in
    # the box); 0 starts: only the design gradients at the source
    e6_starts: int = 1024
    e6_chunk: int = 1024  # starts per compiled call (every chunk runs the same vmapped program)
    e6_seed: int = 0
    e6_outer: int = 20  # multiplier updates
    e6_inner: int = 25  # projected Adam steps per multiplier update (state kept across updates)
    e6_learning_rate: float = 0.05  # Adam, in the normalised variables y in [-1, 1]
    e6_lr_final_fraction: float = 0.01  # exponential decay of the rate over all the steps
    e6_mu0: float = 10.0  # initial penalty parameter (grows x4 while infeasible)
    e6_tol: float = 1e-3  # feasibility / complementarity / objective-change tolerance (KKT test)
    e6_gtol: float = 1e-3  # projected-gradient residual tolerance of the Lagrangian (KKT test)
    e6_de_time_factor: float = 1.0  # differential_evolution budget / the augmented Lagrangian's
    e6_de_popsize: int = 5  # differential_evolution population (per variable)
    chunk: int = (
        2048  # postures per jit call (all grids padded to it: one compilation per structure)
    )
    figures: bool = True

    def validate(self):
        for k in (
            "step_deg",
            "singular_step_deg",
            "singular_fine_deg",
            "sensitivity_step_deg",
            "e6_step_deg",
        ):
            if getattr(self, k) <= 0:
                raise ValueError(f"config key {k!r} must be > 0, got {getattr(self, k)}")
        for k in ("theta1_deg", "theta2_deg"):
            a, b = getattr(self, k)
            if not a < b:
                raise ValueError(
                    f"config key {k!r} must be (min, max) with min < max, got {(a, b)}"
                )
        if len(self.weights) == 0:
            raise ValueError("config key 'weights' must be a non-empty list of numbers > 0")
        if min(self.weights) <= 0:
            raise ValueError(f"config key 'weights' must be > 0, got {self.weights}")
        if self.chunk < 1:
            raise ValueError(f"config key 'chunk' must be >= 1, got {self.chunk}")
        if self.e6_starts < 0 or self.e6_chunk < 1 or self.e6_de_popsize < 1:
            raise ValueError(
                "config keys 'e6_starts' >= 0, 'e6_chunk' >= 1 and 'e6_de_popsize' >= 1 required"
            )
        if self.e6_outer < 1 or self.e6_inner < 1:
            raise ValueError("config keys 'e6_outer' >= 1 and 'e6_inner' >= 1 required")
        for k in (
            "e6_temperature",
            "e6_lever_temperature_m",
            "e6_length_temperature_m",
            "e6_max_shift",
            "e6_length_ratio",
            "e6_learning_rate",
            "e6_mu0",
            "e6_tol",
            "e6_gtol",
            "e6_de_time_factor",
        ):
            if not getattr(self, k) > 0:
                raise ValueError(f"config key {k!r} must be > 0, got {getattr(self, k)}")
        if not 0 < self.e6_lr_final_fraction <= 1:
            raise ValueError(
                f"config key 'e6_lr_final_fraction' must be in (0, 1], got {self.e6_lr_final_fraction}"
            )


def _designs(ra, cfg, **kw):
    ws = (cfg.theta1_deg, cfg.theta2_deg)
    out = {}
    for key in VARIANT_KEYS:
        if key.startswith("serial_"):
            out[key] = ra.Design.paper(
                "serial", serial_capacity=key[len("serial_") :], workspace_deg=ws, **kw
            )
        else:
            out[key] = ra.Design.paper(key, workspace_deg=ws, **kw)
    return out


def _grid(cfg, step):
    t1 = np.deg2rad(np.arange(cfg.theta1_deg[0], cfg.theta1_deg[1] + 1e-9, step))
    t2 = np.deg2rad(np.arange(cfg.theta2_deg[0], cfg.theta2_deg[1] + 1e-9, step))
    T1, T2 = np.meshgrid(t1, t2, indexing="ij")
    return t1, t2, np.stack([T1.ravel(), T2.ravel()], 1)


_JIT_CACHE: dict = {}


def _batched(fn, design, grid, chunk, desc=""):
    """jit(vmap(fn(design, q))) over the grid in chunks (padded to one shape). fn is a module-level
    function and the design a jit argument, so designs of the same structure share one compilation."""
    import jax

    if fn not in _JIT_CACHE:
        _JIT_CACHE[fn] = jax.jit(jax.vmap(fn, in_axes=(None, 0)))
    jf = _JIT_CACHE[fn]
    # the serial readings "equivalent_lever" and "literal" differ only in the torque-limit leaves:
    # give them one static label so that they share a compilation (the label is not used inside)
    d0 = design[0] if isinstance(design, tuple) else design
    if getattr(d0, "revolute", False):
        d0 = d0.replace(serial_capacity="equivalent_lever")
        design = (d0, *design[1:]) if isinstance(design, tuple) else d0
    n = grid.shape[0]
    parts = []  # every call padded to exactly `chunk` postures: one shape for all grids
    for s in progress(range(0, n, chunk), desc=desc, total=(n + chunk - 1) // chunk):
        g = grid[s : s + chunk]
        pad = chunk - g.shape[0]
        if pad:
            g = np.concatenate([g, np.repeat(g[-1:], pad, 0)])
        out = jax.tree_util.tree_map(np.asarray, jf(design, g))
        parts.append(jax.tree_util.tree_map(lambda x, m=g.shape[0] - pad: x[:m], out))
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *parts)


def _map_point(design, q):
    from jaxkin.mechanisms import redundant_arm as ra

    d = ra.capacities_detail(design, q)
    return dict(
        load=d["load"].value,
        vel=d["velocity"].value,
        acc=d["acceleration"].value,
        load_lim=d["load"].limiting,
        vel_lim=d["velocity"].limiting,
        acc_lim=d["acceleration"].limiting,
        load_exact=d["load_exact"],
        valid=d["valid"],
        det_GA=jnp_det(d["G_A"]),
    )


def _maps(ra, design, grid, chunk, desc):
    return _batched(_map_point, design, grid, chunk, desc)


def jnp_det(G):
    import jax.numpy as jnp

    if G.shape[0] == 2:
        return G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    s = jnp.linalg.svd(G, compute_uv=False)
    return s[-1] / s[0]


def _stats(x):
    x = np.asarray(x, float)
    med = float(np.median(x))
    mean = float(np.mean(x))
    p5 = float(np.percentile(x, 5))
    return dict(
        min=float(x.min()),
        p5=p5,
        median=med,
        mean=mean,
        max=float(x.max()),
        cov=float(np.std(x) / mean) if mean > 0 else 0.0,
        p5_over_median=p5 / med if med > 0 else 0.0,
        zero_frac=float(np.mean(x <= 0)),
    )


def _hand(grid, design):
    """Hand position (x, y) in m of every posture of the grid (n, 2), links l1, l2 of design."""
    l1, l2 = float(design.l1), float(design.l2)
    t1, t2 = grid[:, 0], grid[:, 1]
    x = l1 * np.cos(t1) + l2 * np.cos(t1 + t2)
    y = l1 * np.sin(t1) + l2 * np.sin(t1 + t2)
    return x, y


def _pairwise(maps, keys, prefix=""):
    out = {}
    for idx in INDEX_KEYS:
        for a, b in itertools.permutations(keys, 2):
            xa, xb = maps[a][idx], maps[b][idx]
            out[f"{prefix}frac_{idx}_{a}_gt_{b}"] = float(np.mean(xa > xb))
        for a, b in itertools.combinations(keys, 2):
            xa, xb = maps[a][idx], maps[b][idx]
            ok = xb > 0
            r = xa[ok] / xb[ok]
            out[f"{prefix}ratio_median_{idx}_{a}_{b}"] = (
                float(np.median(r)) if r.size else float("nan")
            )
    return out


# ----------------------------------------------------------------------------- E3


def _singular_set(ra, cfg, design, maps_b, t1_axis, t2_axis):
    import jax

    det = jax.jit(jax.vmap(lambda q: jnp_det(ra.kic(design, q)[2])))
    t2s = np.deg2rad(np.arange(cfg.theta2_deg[0], cfg.theta2_deg[1] + 1e-9, cfg.singular_step_deg))
    t1f = np.deg2rad(np.arange(cfg.theta1_deg[0], cfg.theta1_deg[1] + 1e-9, cfg.singular_fine_deg))
    lo, hi, t2r = [], [], []
    for t2 in t2s:
        dv = np.asarray(det(np.stack([t1f, np.full_like(t1f, t2)], 1)))
        k = np.flatnonzero(np.sign(dv[1:]) * np.sign(dv[:-1]) < 0)
        lo += list(t1f[k])
        hi += list(t1f[k + 1])
        t2r += [t2] * k.size
    rows = []
    if lo:
        lo, hi, t2r = np.array(lo), np.array(hi), np.array(t2r)
        slo = np.sign(np.asarray(det(np.stack([lo, t2r], 1))))
        for _ in range(60):  # vectorised bisection
            mid = 0.5 * (lo + hi)
            sm = np.sign(np.asarray(det(np.stack([mid, t2r], 1))))
            same = sm == slo
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
        roots = np.stack([0.5 * (lo + hi), t2r], 1)
        kinfo = jax.jit(jax.vmap(lambda q: ra.kic(design, q)[:3]))(roots)
        J, G_A = np.asarray(kinfo[0]), np.asarray(kinfo[2])
        zero = maps_b["load"].reshape(t1_axis.size, t2_axis.size) <= 0
        for r, Jr, Gr in zip(roots, J, G_A):
            n = np.linalg.svd(Gr)[2][-1]  # null vector: uncontrolled joint motion
            h = Jr @ n  # hand direction of the uncontrolled motion
            ang = np.rad2deg(np.arctan2(h[1], h[0])) % 180.0
            j = int(np.argmin(np.abs(t2_axis - r[1])))
            i = int(np.argmin(np.abs(t1_axis - r[0])))
            col = zero[:, j]
            a = b = i
            while a > 0 and col[a - 1]:
                a -= 1
            while b < col.size - 1 and col[b + 1]:
                b += 1
            band = np.rad2deg(t1_axis[b] - t1_axis[a]) + cfg.step_deg if col[i] else 0.0
            rows.append((np.rad2deg(r[0]), np.rad2deg(r[1]), n[0], n[1], h[0], h[1], ang, band))
    return np.array(rows).reshape(-1, 8)


# ----------------------------------------------------------------------------- E4


def _sizing_point(design, q, req):
    from jaxkin.mechanisms import redundant_arm as ra

    return ra.sizing_at(design, q, req[0], req[1], req[2])


def _sizing_pair(dr, q):
    return _sizing_point(dr[0], q, dr[1])


def _sizing(ra, design, grid, cfg, chunk):
    import jax.numpy as jnp

    req = jnp.array([cfg.F_req, cfg.V_req, cfg.A_req])
    per = _batched(_sizing_pair, (design, req), grid, chunk, "sizing")
    out = {}
    for c in CRITERIA:
        v = per[c]
        k = np.argmax(v, axis=0)
        out[c] = (v.max(axis=0), np.rad2deg(grid[k]))
    return out


# ----------------------------------------------------------------------------- E6

E6_SIGN_TOL_M = 1e-3  # a lever arm may cross zero by this much and still count as "sign kept"
E6_LEVER_SCALE_M = 0.01  # the lever-sign constraints are scaled to units of 1 cm


@dataclasses.dataclass(frozen=True)
class E6Problem:
    """The E6 design problem in normalised variables y in [-1, 1]^d (see :func:`e6_problem`).

    Attributes:
        fc: y -> (f (), c (m,)): the objective (minimised) and the aggregated smooth constraints.
        exact: y -> dict of the exact (non-smooth) quantities on the grid.
        geom: y -> {leg name: (P, Q)} attachment points (m).
        z0: (d,) the source's attachment coordinates (m); z = z0 + e6_max_shift * y.
        lever_index: (m_lever, 2) the (actuator, joint) of each lever-sign constraint.
        source: dict of the source's grid values (F, V, A, lev, L) and the gradient of f at y = 0
            w.r.t. the geometry pytree.
    """

    fc: object
    exact: object
    geom: object
    z0: np.ndarray
    lever_index: np.ndarray
    source: dict


def e6_problem(ra, cfg, base) -> E6Problem:
    """The E6 design problem on the grid of step cfg.e6_step_deg around the design ``base``.

    Variables: the attachment points P, Q of every leg, z = z0 + e6_max_shift * y with y in the
    box [-1, 1]^d (so |shift| <= e6_max_shift per coordinate). Objective (minimised): f = -(mean
    of the three smooth worst cases, load, velocity and acceleration capability, each relative to
    the source's grid minimum), the worst case a 'sum' soft min (a lower bound of the minimum,
    temperature e6_temperature) over the grid. Constraints c <= 0, one per lever arm and one per
    actuator, each aggregated over the grid by a 'sum' soft max (an upper bound of the maximum,
    so c <= 0 implies the exact grid constraint):

    - lever sign: every lever arm G_q^A[a, j] with a nonzero sign at the source keeps that sign at
      every posture, c = softmax_n(-sign0 * lever_n) / E6_LEVER_SCALE_M (temperature
      e6_lever_temperature_m);
    - length ratio: softmax_n(l_n) / softmin_n(l_n) / e6_length_ratio - 1 <= 0 (temperature
      e6_length_temperature_m).

    One jit-compiled call evaluates the source's grid (the scales of the objective, the signs of
    its lever arms) and the gradient of f there (``source['grad']``, a geometry pytree).
    """
    import jax
    import jax.numpy as jnp
    from jax.flatten_util import ravel_pytree

    from jaxkin import optimize

    _, _, grid = _grid(cfg, cfg.e6_step_deg)
    grid = jnp.asarray(grid)

    def with_geom(geom):
        legs = tuple(
            dataclasses.replace(leg, P=geom[leg.name][0], Q=geom[leg.name][1]) for leg in base.legs
        )
        return base.replace(legs=legs)

    def point(d, q):
        F, V, A = ra.capacities(d, q)
        k = ra.kic_all(d, q)
        return F, V, A, k.G_A, k.lengths

    def grid_values(geom):
        d = with_geom(geom)
        return jax.vmap(lambda q: point(d, q))(grid)  # F, V, A (n,), lever (n, N_A, 2), L (n, N_A)

    def smooth_f(F, V, A, scale):
        t = cfg.e6_temperature
        worst = [optimize.soft_min(x / s, t, normalization="sum") for x, s in zip((F, V, A), scale)]
        return -(worst[0] + worst[1] + worst[2]) / 3

    def at_source(geom):
        def f_of(g):
            F, V, A, lev, L = grid_values(g)
            scale = [jax.lax.stop_gradient(jnp.min(x)) for x in (F, V, A)]
            return smooth_f(F, V, A, scale), (F, V, A, lev, L)

        (f, vals), grad = jax.value_and_grad(f_of, has_aux=True)(geom)
        return f, vals, grad

    geom0 = {leg.name: (leg.P, leg.Q) for leg in base.legs}
    f0, (F0, V0, A0, lev0, L0), grad0 = jax.jit(at_source)(geom0)
    scale = (jnp.min(F0), jnp.min(V0), jnp.min(A0))
    mean_lev = np.asarray(jnp.mean(lev0, 0))
    sign0 = np.sign(np.where(np.abs(mean_lev) > 1e-9, mean_lev, 0.0))
    lever_index = np.argwhere(sign0 != 0)
    sel = jnp.asarray(sign0[sign0 != 0])
    ia, ij = jnp.asarray(lever_index[:, 0]), jnp.asarray(lever_index[:, 1])
    z0, unravel = ravel_pytree(geom0)
    z0 = np.asarray(z0)

    def geom(y):
        return unravel(jnp.asarray(z0) + cfg.e6_max_shift * y)

    def signed_levers(lev):  # (n, m_lever) lever arms in the direction of their source sign (m)
        return lev[:, ia, ij] * sel[None]

    def fc(y):
        F, V, A, lev, L = grid_values(geom(y))
        tl, tL = cfg.e6_lever_temperature_m, cfg.e6_length_temperature_m
        c_lever = -optimize.soft_min(signed_levers(lev), tl, axis=0, normalization="sum")
        L_max = optimize.soft_max(L, tL, axis=0, normalization="sum")
        L_min = optimize.soft_min(L, tL, axis=0, normalization="sum")
        c_ratio = L_max / L_min / cfg.e6_length_ratio - 1.0
        return smooth_f(F, V, A, scale), jnp.concatenate([c_lever / E6_LEVER_SCALE_M, c_ratio])

    def exact(y):
        F, V, A, lev, L = grid_values(geom(y))
        worst = jnp.stack([jnp.min(x) / s for x, s in zip((F, V, A), scale)])
        return {
            "worst": worst,
            "worst_mean": jnp.mean(worst),
            "min_signed_lever_m": jnp.min(signed_levers(lev)),
            "length_ratio_max": jnp.max(jnp.max(L, 0) / jnp.min(L, 0)),
            "max_shift_m": cfg.e6_max_shift * jnp.max(jnp.abs(y)),
        }

    source = dict(F=F0, V=V0, A=A0, lev=lev0, L=L0, f=f0, grad=grad0)
    return E6Problem(fc, exact, geom, z0, lever_index, source)


def e6_solver(prob: E6Problem, cfg):
    """The E6 optimiser of one start, y0 -> :class:`jaxkin.optimize.ALResult`: the augmented
    Lagrangian with projected Adam steps in the box [-1, 1]^d, the Adam state warm-started across
    the cfg.e6_outer multiplier updates under one exponentially decaying learning rate
    (e6_learning_rate -> e6_lr_final_fraction x it over all e6_outer x e6_inner steps). Pure:
    ``jax.vmap`` of it runs many starts at once."""
    import jax.numpy as jnp
    import optax

    from jaxkin import optimize

    total = cfg.e6_outer * cfg.e6_inner
    opt = optax.adam(optax.exponential_decay(cfg.e6_learning_rate, total, cfg.e6_lr_final_fraction))

    def one_start(y):
        return optimize.augmented_lagrangian(
            prob.fc,
            y,
            opt,
            outer=cfg.e6_outer,
            inner=cfg.e6_inner,
            mu0=cfg.e6_mu0,
            tol=cfg.e6_tol,
            gtol=cfg.e6_gtol,
            project=lambda x: jnp.clip(x, -1.0, 1.0),
            warm_start=True,
        )

    return one_start


def _e6_feasible(cfg, ex):
    """The exact re-check: every lever arm keeps its sign within E6_SIGN_TOL_M at every grid
    posture, every length ratio <= e6_length_ratio and every shift <= e6_max_shift (both within
    e6_feas_tol relative)."""
    return (
        (np.asarray(ex["min_signed_lever_m"]) >= -E6_SIGN_TOL_M)
        & (np.asarray(ex["length_ratio_max"]) <= cfg.e6_length_ratio * (1 + cfg.e6_feas_tol))
        & (np.asarray(ex["max_shift_m"]) <= cfg.e6_max_shift * (1 + cfg.e6_feas_tol))
    )


def _e6(ra, cfg, base, out):
    """E6: design gradients at the source's geometry, then the constrained optimisation of the
    attachment points by the augmented Lagrangian from cfg.e6_starts starts at once (vmap), every
    optimum re-checked exactly, and differential evolution on the same problem with the same
    wall time.

    The augmented Lagrangian (jaxkin.optimize.augmented_lagrangian) runs projected Adam steps
    in the box [-1, 1]^d (``project``), warm-started across the e6_outer multiplier updates under
    one exponentially decaying learning rate (e6_learning_rate -> e6_lr_final_fraction x it over
    all e6_outer x e6_inner steps). Converged (its KKT test): max violation <= e6_tol,
    projected-gradient residual of the Lagrangian <= e6_gtol, complementarity |lambda_i c_i| <=
    e6_tol and objective change over the last multiplier update <= e6_tol. Start 0 is the
    source's geometry, the others uniform in the box.

    Returns:
        (summary dict, history rows of the best start (outer, 3)).
    """
    import time

    import jax
    import jax.numpy as jnp

    from experiments.baselines import budgeted_de

    t_prob = time.perf_counter()
    prob = e6_problem(ra, cfg, base)
    t_prob = time.perf_counter() - t_prob
    src = prob.source
    names = [leg.name for leg in base.legs]
    d = prob.z0.size
    gnorm = {
        n: float(jnp.sqrt(jnp.sum(src["grad"][n][0] ** 2) + jnp.sum(src["grad"][n][1] ** 2)))
        for n in names
    }
    res = {
        "e6_n_variables": int(d),
        "e6_objective_initial": float(src["f"]),
        "e6_load_min_initial_N": float(jnp.min(src["F"])),
        "e6_vel_min_initial_mps": float(jnp.min(src["V"])),
        "e6_acc_min_initial_mps2": float(jnp.min(src["A"])),
        "e6_grad_finite": bool(all(np.isfinite(v) for v in gnorm.values())),
        "e6_source_compile_and_eval_s": t_prob,
    }
    for n, v in gnorm.items():
        res[f"e6_grad_norm_{n}"] = v
    if cfg.e6_starts == 0:
        return res, np.zeros((0, 3))

    n = cfg.e6_starts
    rng = np.random.default_rng(cfg.e6_seed)
    Y0 = np.concatenate([np.zeros((1, d)), rng.uniform(-1.0, 1.0, (n - 1, d))])
    one_start = e6_solver(prob, cfg)
    ch = min(cfg.e6_chunk, n)
    t0 = time.perf_counter()
    run = jax.jit(jax.vmap(one_start)).lower(jnp.asarray(Y0[:ch])).compile()
    t_compile = time.perf_counter() - t0
    al = _chunks(run, Y0, ch, "E6 augmented Lagrangian")
    wall = time.perf_counter() - t0
    Y = np.asarray(al.params)

    # the exact re-check (and the baseline's generations): one compiled batch of npop rows
    npop = cfg.e6_de_popsize * d

    def check(y):
        f, c = prob.fc(y)
        return {"f": f, "c": c, **prob.exact(y)}

    t1 = time.perf_counter()
    batch = jax.jit(jax.vmap(check)).lower(jnp.zeros((npop, d))).compile()
    t_batch_compile = time.perf_counter() - t1
    ex = _chunks(batch, Y, npop, "E6 exact check")
    f = np.asarray(ex["f"])
    feas = _e6_feasible(cfg, ex) & np.isfinite(f)
    conv = np.asarray(al.converged, bool) & np.isfinite(f)
    pool = np.nonzero(feas)[0] if feas.any() else np.nonzero(np.isfinite(f))[0]
    best = int(pool[np.argmin(f[pool])])
    fo = f[feas]
    near = feas & (f <= f[best] + 0.01 * abs(f[best]))  # within 1 % of the best feasible
    pct = lambda q: float(np.percentile(fo, q)) if fo.size else float("nan")  # noqa: E731
    Zs = prob.z0[None] + cfg.e6_max_shift * Y
    r = {
        "e6_al.method": "jaxkin.optimize.augmented_lagrangian (projected Adam, warm-started)",
        "e6_al.n_starts": int(n),
        "e6_al.n_constraints": int(np.asarray(al.constraints).shape[1]),
        "e6_al.wall_s": wall,
        "e6_al.compile_s": t_compile,
        "e6_al.evaluations": int(n * cfg.e6_outer * (cfg.e6_inner + 1)),
        "e6_al.converged_fraction": float(np.mean(conv)),
        "e6_al.feasible_fraction": float(np.mean(feas)),
        "e6_al.converged_feasible_fraction": float(np.mean(conv & feas)),
        "e6_al.smooth_feasible_fraction": float(
            np.mean(np.asarray(al.max_violation) <= cfg.e6_tol)
        ),
        "e6_al.stationarity_median": float(np.median(np.asarray(al.stationarity))),
        "e6_al.stationarity_p90": float(np.percentile(np.asarray(al.stationarity), 90)),
        "e6_al.objective_start0_final": float(f[0]),
        "e6_al.start0_exact_feasible": bool(feas[0]),
        "e6_al.start0_converged": bool(conv[0]),
        "e6_al.objective_best": float(f[best]),
        "e6_al.best_start": best,
        "e6_al.best_exact_feasible": bool(feas[best]),
        "e6_al.best_converged": bool(conv[best]),
        "e6_al.best_max_violation": float(np.asarray(al.max_violation)[best]),
        "e6_al.best_stationarity": float(np.asarray(al.stationarity)[best]),
        "e6_al.optima_objective_min": pct(0),
        "e6_al.optima_objective_p10": pct(10),
        "e6_al.optima_objective_median": pct(50),
        "e6_al.optima_objective_p90": pct(90),
        "e6_al.optima_objective_max": pct(100),
        "e6_al.optima_within_1pct_of_best": int(np.sum(near)),
        # spread of the near-best designs: the largest coordinate range among them (m)
        "e6_al.optima_within_1pct_design_range_m": float(np.max(np.ptp(Zs[near], axis=0)))
        if near.any()
        else float("nan"),
        "e6_al.check_compile_s": t_batch_compile,
    }
    for k in ("worst_mean", "min_signed_lever_m", "length_ratio_max", "max_shift_m"):
        r[f"e6_al.best_exact_{k}"] = float(np.asarray(ex[k])[best])
    for j, name in enumerate(INDEX_KEYS):
        r[f"e6_al.best_exact_{name}_rel"] = float(np.asarray(ex["worst"])[best][j])

    def one_row(y):  # the batch on a single design (padded to npop rows)
        o = batch(jnp.asarray(np.repeat(np.asarray(y, float)[None], npop, 0)))
        return jax.tree_util.tree_map(lambda v: np.asarray(v)[0], o)

    ex0 = one_row(np.zeros(d))
    r["e6_al.objective_source"] = float(ex0["f"])
    r["e6_al.source_exact_feasible"] = bool(_e6_feasible(cfg, ex0))
    r["e6_al.source_max_constraint"] = float(np.max(ex0["c"]))

    # the gradient-free practice on the same f and c (the same box), the same wall time
    de = budgeted_de(
        lambda Xp: (lambda o: (np.asarray(o["f"]), np.asarray(o["c"])))(batch(jnp.asarray(Xp))),
        [(-1.0, 1.0)] * d,
        wall * cfg.e6_de_time_factor,
        popsize=cfg.e6_de_popsize,
        maxiter=100000,
        seed=cfg.e6_seed,
        n_constraints=r["e6_al.n_constraints"],
        reject_nonfinite=True,
    )
    exb = one_row(de.x)
    de_feas = bool(_e6_feasible(cfg, exb))
    r.update(
        {
            "baseline.method": "scipy.optimize.differential_evolution (constraints)",
            "baseline.objective_best": de.fun,
            "baseline.wall_s": de.wall_s,
            "baseline.budget_s": de.budget_s,
            "baseline.evaluations": de.evaluations,
            "baseline.generations": de.generations,
            "baseline.stopped_by": de.stopped_by,
            "baseline.max_constraint": float(np.max(exb["c"])),
            "baseline.exact_feasible": de_feas,
            "baseline.exact_worst_mean": float(exb["worst_mean"]),
            "baseline.exact_min_signed_lever_m": float(exb["min_signed_lever_m"]),
            "baseline.exact_length_ratio_max": float(exb["length_ratio_max"]),
        }
    )
    # which method wins: the better exactly feasible optimum (lower f); a tie within 1e-3
    fa = float(f[best]) if feas[best] else np.inf
    fb = float(de.fun) if de_feas else np.inf
    if not (np.isfinite(fa) or np.isfinite(fb)):
        winner = "neither (no exactly feasible optimum)"
    elif np.isfinite(fa) and np.isfinite(fb) and abs(fa - fb) <= 1e-3 * max(1.0, abs(fa)):
        winner = "tie"
    else:
        winner = "augmented_lagrangian" if fa < fb else "differential_evolution"
    r["e6.winner"] = winner

    # the source's geometry and the best optimum, exactly on the grid
    wb = np.asarray(ex["worst"])[best]  # relative to the source's minima
    r.update(
        {
            "e6_objective_final": float(f[best]),
            "e6_load_min_final_N": float(wb[0] * res["e6_load_min_initial_N"]),
            "e6_vel_min_final_mps": float(wb[1] * res["e6_vel_min_initial_mps"]),
            "e6_acc_min_final_mps2": float(wb[2] * res["e6_acc_min_initial_mps2"]),
            "e6_min_signed_lever_m": r["e6_al.best_exact_min_signed_lever_m"],
            "e6_lever_signs_kept": bool(r["e6_al.best_exact_min_signed_lever_m"] >= -E6_SIGN_TOL_M),
            "e6_length_ratio_max_final": r["e6_al.best_exact_length_ratio_max"],
        }
    )
    g0, gb = prob.geom(jnp.zeros(d)), prob.geom(jnp.asarray(Y[best]))
    rows = []
    for k, nm in enumerate(names):
        for i in (0, 1):
            a, b = np.asarray(g0[nm][i]), np.asarray(gb[nm][i])
            rows.append((k + 1, i, a[0], a[1], b[0], b[1]))
    rows = np.array(rows)
    write_csv(out / "e6_geometry.csv", dict(actuator=rows[:, 0], point_is_Q=rows[:, 1], x0_m=rows[:, 2],
                                           y0_m=rows[:, 3], x_opt_m=rows[:, 4], y_opt_m=rows[:, 5]))  # fmt: skip
    hist = np.asarray(al.history)[best]
    write_csv(
        out / "e6_history.csv",
        dict(
            outer=np.arange(1, len(hist) + 1),
            objective=hist[:, 0],
            max_violation=hist[:, 1],
            stationarity=hist[:, 2],
        ),
    )
    write_csv(
        out / "e6_al_optima.csv",
        {
            "start": np.arange(n),
            "objective": f,
            "converged": conv.astype(float),
            "exact_feasible": feas.astype(float),
            "max_violation": np.asarray(al.max_violation, float),
            "stationarity": np.asarray(al.stationarity, float),
            "exact_worst_mean": np.asarray(ex["worst_mean"]),
            "min_signed_lever_m": np.asarray(ex["min_signed_lever_m"]),
            "length_ratio_max": np.asarray(ex["length_ratio_max"]),
            "max_shift_m": np.asarray(ex["max_shift_m"]),
        },
    )
    res.update(r)
    return res, hist


def _chunks(fn, X, chunk, desc):
    """fn (jitted, vmapped) over the rows of X in chunks of ``chunk`` (the last one padded with
    row 0, also when X has fewer rows: every call has the shape (chunk, ...), one compilation per
    chunk size); the outputs concatenated."""
    import jax
    import jax.numpy as jnp

    n, ch = len(X), chunk
    pad = (-n) % ch
    Xp = np.concatenate([X, np.repeat(X[:1], pad, 0)])
    parts = [
        jax.tree_util.tree_map(np.asarray, fn(jnp.asarray(Xp[i : i + ch])))
        for i in progress(range(0, n + pad, ch), desc=desc)
    ]
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:n], *parts)


# ----------------------------------------------------------------------------- figures


def _figures(out, cfg, maps, t1, t2, hand, sing):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n1, n2 = t1.size, t2.size
    X2, X1 = np.rad2deg(t2), np.rad2deg(t1)
    hx, hy = hand
    hx, hy = hx.reshape(n1, n2), hy.reshape(n1, n2)
    units = dict(
        load="load capacity (N)",
        vel="velocity capacity (m/s)",
        acc="acceleration capacity (m/s$^2$)",
    )
    for space in ("joint", "hand"):
        fig, axs = plt.subplots(
            3, len(VARIANT_KEYS), figsize=(3.2 * len(VARIANT_KEYS), 9), squeeze=False
        )
        for r, idx in enumerate(INDEX_KEYS):
            vmax = max(np.percentile(maps[k][idx], 99) for k in VARIANT_KEYS)
            for c, key in enumerate(VARIANT_KEYS):
                ax = axs[r, c]
                Z = maps[key][idx].reshape(n1, n2)
                if space == "joint":
                    m = ax.pcolormesh(
                        X2, X1, Z, shading="nearest", vmin=0, vmax=vmax, cmap="viridis"
                    )
                    if key == "biarticular":
                        ax.contour(X2, X1, maps[key]["det_GA"].reshape(n1, n2), [0.0], colors="r")
                    ax.set_xlabel("theta2 (deg)")
                    ax.set_ylabel("theta1 (deg)")
                else:
                    m = ax.pcolormesh(
                        hx, hy, Z, shading="nearest", vmin=0, vmax=vmax, cmap="viridis"
                    )
                    if key == "biarticular":
                        ax.contour(hx, hy, maps[key]["det_GA"].reshape(n1, n2), [0.0], colors="r")
                    ax.set_aspect("equal")
                    ax.set_xlabel("x_H (m)")
                    ax.set_ylabel("y_H (m)")
                ax.set_title(f"{key}\n{units[idx]}", fontsize=8)
                fig.colorbar(m, ax=ax)
        fig.tight_layout()
        figure(out / f"maps_{space}.png", fig)
    fig, axs = plt.subplots(2, 3, figsize=(12, 7))
    for r, key in enumerate(("biarticular", "redundant4")):
        for c, idx in enumerate(INDEX_KEYS):
            ax = axs[r, c]
            Z = maps[key][f"{idx}_lim"].reshape(n1, n2) + 1.0
            m = ax.pcolormesh(X2, X1, Z, shading="nearest", cmap="tab10", vmin=0.5, vmax=10.5)
            ax.set_title(f"{key}: limiting actuator ({idx})", fontsize=8)
            ax.set_xlabel("theta2 (deg)")
            ax.set_ylabel("theta1 (deg)")
            fig.colorbar(m, ax=ax, ticks=range(1, 7))
    fig.tight_layout()
    figure(out / "limiting_actuator.png", fig)
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key in zip(axs, ("redundant2", "redundant4")):
        mn = maps[key]["load"]
        ratio = np.where(mn > 0, maps[key]["load_exact"] / np.where(mn > 0, mn, 1), np.nan)
        m = ax.pcolormesh(X2, X1, ratio.reshape(n1, n2), shading="nearest", cmap="magma")
        ax.set_title(f"{key}: exact (zonogon) / min-norm load capacity", fontsize=8)
        ax.set_xlabel("theta2 (deg)")
        ax.set_ylabel("theta1 (deg)")
        fig.colorbar(m, ax=ax)
    fig.tight_layout()
    figure(out / "e7_zonogon_ratio.png", fig)


# ----------------------------------------------------------------------------- the study


@study("redundant_arm", Config)
def run(cfg: Config, out: Path) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxkin.mechanisms import redundant_arm as ra

    out = Path(out)
    summary: dict = {}
    t1, t2, grid = _grid(cfg, cfg.step_deg)
    designs = _designs(ra, cfg)
    summary["serial_torque_limit_shoulder_Nm"] = float(
        designs["serial_equivalent_lever"].torque_limit[0]
    )
    summary["serial_torque_limit_elbow_Nm"] = float(
        designs["serial_equivalent_lever"].torque_limit[1]
    )
    summary["n_postures"] = int(grid.shape[0])

    # E1 maps
    maps = {k: _maps(ra, d, grid, cfg.chunk, f"E1 {k}") for k, d in designs.items()}
    hx, hy = _hand(grid, designs["redundant4"])
    cols = dict(
        theta1_deg=np.rad2deg(grid[:, 0]), theta2_deg=np.rad2deg(grid[:, 1]), x_H_m=hx, y_H_m=hy
    )
    for k in VARIANT_KEYS:
        for idx in INDEX_KEYS:
            cols[f"{idx}_{k}"] = maps[k][idx]
            cols[f"{idx}_limiting_{k}"] = maps[k][f"{idx}_lim"] + 1
    write_csv(out / "maps.csv", cols)

    # E2 statistics
    rad = np.hypot(hx, hy)
    inner, outer = rad <= np.percentile(rad, 25), rad >= np.percentile(rad, 75)
    stat_rows = []
    for k in VARIANT_KEYS:
        for idx in INDEX_KEYS:
            x = maps[k][idx]
            st = _stats(x)
            for s, v in st.items():
                summary[f"{idx}_{s}_{k}"] = v
            mo = np.median(x[outer])
            summary[f"radial_ratio_{idx}_{k}"] = (
                float(np.median(x[inner]) / mo) if mo > 0 else float("nan")
            )
            summary[f"radial_corr_{idx}_{k}"] = (
                float(np.corrcoef(x, rad)[0, 1]) if np.std(x) > 0 else 0.0
            )
            stat_rows.append([VARIANT_KEYS.index(k), INDEX_KEYS.index(idx)] + list(st.values()))
    sr = np.array(stat_rows)
    write_csv(
        out / "stats.csv",
        {
            "variant": sr[:, 0],
            "index": sr[:, 1],
            **{s: sr[:, 2 + i] for i, s in enumerate(_stats([1.0]))},
        },
    )
    summary.update(_pairwise(maps, VARIANT_KEYS))

    # E3 singular set of (2); rank of G_q^A for (3), (4)
    sing = _singular_set(ra, cfg, designs["biarticular"], maps["biarticular"], t1, t2)
    summary["biarticular_singular_found"] = bool(sing.shape[0] > 0)
    summary["biarticular_singular_roots"] = int(sing.shape[0])
    if sing.shape[0]:
        write_csv(out / "biarticular_singular.csv", dict(theta1_deg=sing[:, 0], theta2_deg=sing[:, 1],
                  n1=sing[:, 2], n2=sing[:, 3], hand_dx=sing[:, 4], hand_dy=sing[:, 5],
                  unresisted_angle_deg=sing[:, 6], zero_band_theta1_deg=sing[:, 7]))  # fmt: skip
        summary["biarticular_unresisted_angle_deg_median"] = float(np.median(sing[:, 6]))
        summary["biarticular_zero_band_deg_median"] = float(np.median(sing[:, 7]))
    summary["biarticular_zero_frac_all"] = float(np.mean(maps["biarticular"]["load"] <= 0))
    for k in ("redundant2", "redundant4"):
        summary[f"{k}_min_inv_cond_GA"] = float(np.min(maps[k]["det_GA"]))

    # E4 sizing of (4)
    d4 = designs["redundant4"]
    sz = _sizing(ra, d4, grid, cfg, cfg.chunk)
    names = [leg.name for leg in d4.legs]
    table = {"actuator": np.arange(1, 7)}
    for c in CRITERIA:
        table[f"{c}_N"] = sz[c][0]
        table[f"{c}_theta1_deg"] = sz[c][1][:, 0]
        table[f"{c}_theta2_deg"] = sz[c][1][:, 1]
        for n, name in enumerate(names):
            summary[f"size_{name}_{c}_N"] = float(sz[c][0][n])
    write_csv(out / "sizing.csv", table)
    for w in cfg.weights:
        dw = ra.Design.paper(
            "redundant4",
            W_A=np.diag([1, 1, 1, 1, w, w]),
            workspace_deg=(cfg.theta1_deg, cfg.theta2_deg),
        )
        szw = _sizing(ra, dw, grid, cfg, cfg.chunk)
        for c in CRITERIA:
            for n, name in enumerate(names):
                summary[f"size_w{w:g}_{name}_{c}_N"] = float(szw[c][0][n])
    _, _, grid45 = _grid(
        dataclasses.replace(cfg, theta2_deg=(cfg.elbow_min_alt_deg, cfg.theta2_deg[1])),
        cfg.step_deg,
    )
    sz45 = _sizing(ra, d4, grid45, cfg, cfg.chunk)
    for c in CRITERIA:
        for n, name in enumerate(names):
            summary[f"size_elbow{cfg.elbow_min_alt_deg:g}_{name}_{c}_N"] = float(sz45[c][0][n])

    # E5 sensitivity (coarser grid; baseline recomputed on the same grid)
    _, _, gs = _grid(cfg, cfg.sensitivity_step_deg)
    cases = {"base": {}}
    for s in cfg.sensitivity_scales:
        cases[f"scale{s:g}"] = dict(lever_scale=s)
    if cfg.sensitivity_leg_masses:
        cases["legmass"] = None
    sens_rows = []
    for case, kw in cases.items():
        if kw is None:
            ds = {
                k: ra.with_leg_masses(
                    d, cfg.leg_m_c, cfg.leg_I_c, cfg.leg_s_c, cfg.leg_m_r, cfg.leg_I_r, cfg.leg_s_r
                )
                for k, d in _designs(ra, cfg).items()
            }
        else:
            ds = _designs(ra, cfg, **kw)
        mp = {k: _maps(ra, d, gs, cfg.chunk, f"E5 {case} {k}") for k, d in ds.items()}
        pw = _pairwise(mp, VARIANT_KEYS)
        for idx in INDEX_KEYS:
            for k in VARIANT_KEYS:
                summary[f"e5_{case}_{idx}_median_{k}"] = float(np.median(mp[k][idx]))
            key = f"frac_{idx}_redundant4_gt_serial_equivalent_lever"
            summary[f"e5_{case}_{key}"] = pw[key]
            key2 = f"frac_{idx}_redundant2_gt_biarticular"
            summary[f"e5_{case}_{key2}"] = pw[key2]
        szs = _sizing(ra, ds["redundant4"], gs, cfg, cfg.chunk)
        for c in CRITERIA:
            for n, name in enumerate(names):
                summary[f"e5_{case}_size_{name}_{c}_N"] = float(szs[c][0][n])
                sens_rows.append((list(cases).index(case), CRITERIA.index(c), n + 1, szs[c][0][n]))
    sr = np.array(sens_rows)
    write_csv(
        out / "e5_sizes.csv",
        dict(case=sr[:, 0], criterion=sr[:, 1], actuator=sr[:, 2], size_N=sr[:, 3]),
    )

    # E6 design gradients and optimisation
    e6, hist = _e6(ra, cfg, d4, out)
    summary.update(e6)

    # E7 exact load capacity (zonogon) vs min-norm
    for k in ("biarticular", "redundant2", "redundant4"):
        mn, ex = maps[k]["load"], maps[k]["load_exact"]
        ok = mn > 0
        r = ex[ok] / mn[ok]
        summary[f"e7_ratio_median_{k}"] = float(np.median(r)) if r.size else float("nan")
        summary[f"e7_ratio_max_{k}"] = float(np.max(r)) if r.size else float("nan")
        summary[f"e7_exact_ge_minnorm_{k}"] = bool(np.all(ex >= mn * (1 - 1e-9) - 1e-9))
        summary[f"e7_load_exact_min_{k}"] = float(ex.min())
        summary[f"e7_load_exact_median_{k}"] = float(np.median(ex))

    if cfg.figures:
        _figures(out, cfg, maps, t1, t2, (hx, hy), sing)
        import matplotlib.pyplot as plt

        if len(hist):
            fig, ax = plt.subplots(figsize=(5, 3.5))
            x = np.arange(1, len(hist) + 1)
            ax.plot(x, hist[:, 0], "o-", label="objective")
            ax.set_xlabel("multiplier update (best start)")
            ax.set_ylabel("objective (-mean smooth worst case)")
            ax2 = ax.twinx()
            ax2.semilogy(x, np.maximum(hist[:, 1], 1e-12), "r.--", label="max violation")
            ax2.semilogy(x, np.maximum(hist[:, 2], 1e-12), "g.--", label="KKT residual")
            ax2.set_ylabel("max violation, projected-gradient residual")
            fig.legend(fontsize=7)
            fig.tight_layout()
            figure(out / "e6_history.png", fig)
    _notes(out, cfg, summary)
    return summary


def _notes(out, cfg, s):
    f = lambda k: f"{s[k]:.4g}" if isinstance(s.get(k), float) else str(s.get(k))
    lines = [
        "Redundantly actuated anthropomorphic arm modules (Lee, Yi and Kwak 1995) with the ASSUMED actuator",
        "geometry of the spec (section 2.3: the source's Fig. 4 is not available), so no map or size can be",
        "compared number for number with the source; the spec quotes no published values. What can be",
        "compared is the source's qualitative claim (redundant actuation raises and evens out the capabilities).",
        "",
        f"Grid: {s['n_postures']} postures, step {cfg.step_deg:g} deg, theta1 {cfg.theta1_deg}, theta2 {cfg.theta2_deg} deg, W = I.",
        f"Serial equivalent-lever torque limits: {f('serial_torque_limit_shoulder_Nm')} / {f('serial_torque_limit_elbow_Nm')} N m "
        f"(spec 2.4: {SPEC_TORQUE_LIMITS_NM[0]:g} / {SPEC_TORQUE_LIMITS_NM[1]:g}).",
        "",
        "| index | serial (eq. lever) | serial (literal) | serial (linear) | bi-articular | redundant2 | redundant4 |",
        "|---|---|---|---|---|---|---|",
    ]
    for idx in INDEX_KEYS:
        lines.append(
            f"| {idx} median | " + " | ".join(f(f"{idx}_median_{k}") for k in VARIANT_KEYS) + " |"
        )
        lines.append(
            f"| {idx} min | " + " | ".join(f(f"{idx}_min_{k}") for k in VARIANT_KEYS) + " |"
        )
    lines += [
        "",
        f"Source claim 'redundancy improves': fraction of postures where redundant4 > serial (eq. lever): load "
        f"{f('frac_load_redundant4_gt_serial_equivalent_lever')}, velocity {f('frac_vel_redundant4_gt_serial_equivalent_lever')}, "
        f"acceleration {f('frac_acc_redundant4_gt_serial_equivalent_lever')}; redundant2 > bi-articular: load "
        f"{f('frac_load_redundant2_gt_biarticular')}.",
        f"Bi-articular singular set found: {s['biarticular_singular_found']} ({s.get('biarticular_singular_roots')} roots at "
        f"{cfg.singular_step_deg:g} deg steps of theta2); median angle of the unresisted hand direction "
        f"{f('biarticular_unresisted_angle_deg_median')} deg; zero fraction of its maps {f('biarticular_zero_frac_all')}.",
        "",
        f"Sizing of redundant4 (N, maxima over the {cfg.step_deg:g} deg grid; no local refinement of the maxima was run):",
        "",
        f"| actuator | gravity | {cfg.F_req:g} N | {cfg.V_req:g} m/s paper | {cfg.V_req:g} m/s tight | {cfg.A_req:g} m/s^2 |",
        "|---|---|---|---|---|---|",
    ]
    for n in range(1, 7):
        lines.append(f"| a{n} | " + " | ".join(f(f"size_a{n}_{c}_N") for c in CRITERIA) + " |")
    lines += [
        "",
        _e6_note(cfg, s),
        "",
        f"E7: exact (zonogon) / min-norm load capacity, median: redundant2 {f('e7_ratio_median_redundant2')}, redundant4 "
        f"{f('e7_ratio_median_redundant4')}, bi-articular {f('e7_ratio_median_biarticular')} (must be 1: non-redundant).",
        "",
        "Gaps: all absolute numbers depend on the assumed attachment geometry, CoM positions and workspace; the",
        f"sizing maxima are grid maxima ({cfg.step_deg:g} deg), not refined by local optimisation.",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")


def _e6_note(cfg, s):
    f = lambda k: f"{s[k]:.4g}" if isinstance(s.get(k), float) else str(s.get(k))  # noqa: E731
    head = (
        f"E6: design gradients of the mean smooth worst case at the source's geometry (grid "
        f"{cfg.e6_step_deg:g} deg) finite: {s['e6_grad_finite']}."
    )
    if "e6_al.n_starts" not in s:
        return head + " Optimisation not run (e6_starts = 0)."
    win = {
        "augmented_lagrangian": "the augmented Lagrangian wins (a lower exactly feasible objective)",
        "differential_evolution": "differential evolution wins (a lower exactly feasible objective)",
        "tie": "a tie (the two exactly feasible optima within 0.1 %)",
    }.get(s["e6.winner"], s["e6.winner"])
    return (
        head + f" Constrained optimisation of the {s['e6_n_variables']} attachment coordinates: "
        f"maximise the mean of the three smooth worst cases (relative to the source's minima) "
        f"subject to {s['e6_al.n_constraints']} constraints, each a conservative smooth maximum "
        f"over the grid (the 'sum' soft max bounds the maximum from above, so a point feasible for "
        f"it is feasible for the exact grid constraint): every lever arm keeps its sign at the "
        f"source (units of {E6_LEVER_SCALE_M * 100:g} cm, temperature "
        f"{cfg.e6_lever_temperature_m * 1e3:g} mm) and every length ratio <= "
        f"{cfg.e6_length_ratio:g} (temperature {cfg.e6_length_temperature_m * 1e3:g} mm); the shifts "
        f"in the box |shift| <= {cfg.e6_max_shift:g} m by projection. jaxkin.optimize."
        f"augmented_lagrangian from {s['e6_al.n_starts']} starts at once (vmap, {cfg.e6_chunk} per "
        f"call; start 0 the source's geometry, the others uniform in the box, seed {cfg.e6_seed}): "
        f"{cfg.e6_outer} multiplier updates x {cfg.e6_inner} projected Adam steps, the Adam state "
        f"kept across the updates, learning rate {cfg.e6_learning_rate:g} decaying to "
        f"{cfg.e6_lr_final_fraction:g} x it, mu0 {cfg.e6_mu0:g}; {f('e6_al.wall_s')} s (of which "
        f"compilation {f('e6_al.compile_s')} s), {s['e6_al.evaluations']} evaluations of f, c and "
        f"their VJP. KKT test (converged): max violation <= {cfg.e6_tol:g}, projected-gradient "
        f"residual of the Lagrangian <= {cfg.e6_gtol:g} (median {f('e6_al.stationarity_median')}, "
        f"90th percentile {f('e6_al.stationarity_p90')}), complementarity <= {cfg.e6_tol:g} and "
        f"objective change over the last update <= {cfg.e6_tol:g}: converged "
        f"{f('e6_al.converged_fraction')}, feasible for the smooth constraints "
        f"{f('e6_al.smooth_feasible_fraction')}, exactly feasible (every optimum re-checked on the "
        f"grid: smallest signed lever >= -{E6_SIGN_TOL_M * 1e3:g} mm, length ratio and shift within "
        f"{cfg.e6_feas_tol:g} relative) {f('e6_al.feasible_fraction')}, both "
        f"{f('e6_al.converged_feasible_fraction')}. Spread of the exactly feasible optima: "
        f"objective min {f('e6_al.optima_objective_min')}, 10th percentile "
        f"{f('e6_al.optima_objective_p10')}, median {f('e6_al.optima_objective_median')}, 90th "
        f"{f('e6_al.optima_objective_p90')}, max {f('e6_al.optima_objective_max')}; "
        f"{s['e6_al.optima_within_1pct_of_best']} starts within 1 % of the best, their designs "
        f"spanning up to {f('e6_al.optima_within_1pct_design_range_m')} m per coordinate. Best "
        f"(start {s['e6_al.best_start']}, converged {s['e6_al.best_converged']}): objective "
        f"{f('e6_al.objective_best')} (the source's geometry {f('e6_al.objective_source')}, exactly "
        f"feasible {s['e6_al.source_exact_feasible']}, largest constraint "
        f"{f('e6_al.source_max_constraint')}), exact worst cases load "
        f"{f('e6_al.best_exact_load_rel')}, velocity {f('e6_al.best_exact_vel_rel')}, acceleration "
        f"{f('e6_al.best_exact_acc_rel')} x the source's ({f('e6_load_min_initial_N')} -> "
        f"{f('e6_load_min_final_N')} N, {f('e6_vel_min_initial_mps')} -> "
        f"{f('e6_vel_min_final_mps')} m/s, {f('e6_acc_min_initial_mps2')} -> "
        f"{f('e6_acc_min_final_mps2')} m/s^2), largest length ratio "
        f"{f('e6_al.best_exact_length_ratio_max')}, smallest signed lever "
        f"{f('e6_al.best_exact_min_signed_lever_m')} m. Differential evolution on the same f and "
        f"c (scipy's constraint handling, the same box, a budget of the same wall time, its batch "
        f"compiled beforehand, {f('e6_al.check_compile_s')} s not counted): objective "
        f"{f('baseline.objective_best')} after {f('baseline.wall_s')} s, "
        f"{s['baseline.evaluations']} evaluations, {s['baseline.generations']} generations, "
        f"exactly feasible {s['baseline.exact_feasible']} (largest constraint "
        f"{f('baseline.max_constraint')}), exact worst-case mean "
        f"{f('baseline.exact_worst_mean')}. Verdict: {win}. " + _e6_reading(cfg, s)
    )


def _e6_reading(cfg, s):
    """What the E6 numbers say (convergence, the exact re-check, the baseline), from s alone."""
    f = lambda k: f"{s[k]:.3g}" if isinstance(s.get(k), float) else str(s.get(k))  # noqa: E731
    conv = s["e6_al.converged_fraction"]
    parts = []
    if conv == 0.0:
        parts.append(
            f"No start passes the KKT test: the projected-gradient residual of the Lagrangian "
            f"stays at a median {f('e6_al.stationarity_median')} (tolerance {cfg.e6_gtol:g}) while "
            f"the learning rate has decayed to {cfg.e6_lr_final_fraction:g} x its start, so the "
            f"iterates stop moving before a KKT point of the smooth problem: the optima are "
            f"approximate, and their spread mixes different basins with unfinished runs."
        )
    else:
        parts.append(
            f"{f('e6_al.converged_fraction')} of the starts pass the KKT test (median residual "
            f"{f('e6_al.stationarity_median')})."
        )
    parts.append(
        f"Exact re-check: {f('e6_al.smooth_feasible_fraction')} of the optima are feasible for "
        f"the (conservative) smooth constraints within "
        f"{cfg.e6_tol:g} and {f('e6_al.feasible_fraction')} exactly on the grid (the source's "
        f"geometry itself is {'' if s['e6_al.source_exact_feasible'] else 'not '}exactly feasible)."
    )
    a = -s["e6_al.objective_best"] if s["e6_al.best_exact_feasible"] else float("nan")
    b = -s["baseline.objective_best"] if s["baseline.exact_feasible"] else float("nan")
    parts.append(
        f"At equal wall time ({f('e6_al.wall_s')} s for the augmented Lagrangian, its compilation "
        f"{f('e6_al.compile_s')} s included; DE's batch compilation not counted) the smooth "
        f"worst-case means are {a:.4g} (augmented Lagrangian, best of {s['e6_al.n_starts']} "
        f"starts, {s['e6_al.evaluations']} evaluations with their VJP) and {b:.4g} "
        f"(differential evolution, one population, {s['baseline.evaluations']} evaluations "
        f"without gradients, {s['baseline.generations']} generations, stopped by "
        f"{s['baseline.stopped_by']})."
    )
    return " ".join(parts)

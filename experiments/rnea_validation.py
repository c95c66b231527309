"""Study ``rnea_validation``: jaxkin's RNEA, RNEA with external forces and CRBA against
Pinocchio, and RNEA against MuJoCo's ``mj_inverse`` on the exported MJCF, on random trees.

Random trees: random parents (depth-first numbering, as Pinocchio's CRBA requires; MuJoCo is
also checked on randomly numbered trees through the dof map), joint kinds (25 % prismatic),
axes, placements, masses and inertias (solid ellipsoids). For each size a few random
topologies are drawn; each topology gets many random designs (axes, placements, inertias),
stacked into one batched Model so that jaxkin evaluates them under ``jit(vmap)`` with one
compilation per topology (generic axes). One more tree per size keeps coordinate axes and
exercises the structure-folded path.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from experiments.runner import figure, progress, study, write_csv


@dataclasses.dataclass(frozen=True)
class Config:
    max_bodies: int = 15
    topologies_per_size: int = 2
    designs_per_topology: int = 20
    seed: int = 0

    def validate(self):
        if self.max_bodies < 1:
            raise ValueError(f"max_bodies must be >= 1, got {self.max_bodies}")
        if self.topologies_per_size < 1 or self.designs_per_topology < 1:
            raise ValueError("topologies_per_size and designs_per_topology must be >= 1")


CHECKS = {
    "rnea_pin": "RNEA vs Pinocchio",
    "rnea_fext_pin": "RNEA + f_ext vs Pinocchio",
    "crba_pin": "CRBA vs Pinocchio",
    "rnea_mujoco": "RNEA vs MuJoCo mj_inverse",
}


@study("rnea_validation", Config)
def run(cfg: Config, out: Path) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)

    import jaxkin as jk
    from experiments import peers
    from jaxkin.testing import random_tree

    rng = np.random.default_rng(cfg.seed)
    rows = {k: [] for k in ("nb", "topology", "folded", *CHECKS, "vmap_loop")}
    sizes = range(1, cfg.max_bodies + 1)
    batched_rnea = jax.jit(jax.vmap(jk.rnea, in_axes=(0, 0, 0, 0, 0)))
    batched_crba = jax.jit(jax.vmap(jk.mass_matrix, in_axes=(0, 0)))
    jobs = [(nb, t) for nb in sizes for t in range(cfg.topologies_per_size + 1)]
    for nb, t in progress(jobs, desc="rnea_validation"):
        base_seed = cfg.seed * 1_000_003 + nb * 1000 + t
        folded = t == cfg.topologies_per_size  # the last one: coordinate axes, folded path
        proto = random_tree(base_seed, nb)
        n = 1 if folded else cfg.designs_per_topology
        models = [
            random_tree(
                base_seed * 7919 + d,
                nb,
                parents=proto.parents,
                kinds=proto.kinds,
                p_coordinate_axis=1.0 if folded else 0.0,
                exploit_structure=folded,
            )
            for d in range(n)
        ]
        if folded:
            # same folded structure needed for stacking: use the one tree
            models = models[:1]
        stacked = jax.tree_util.tree_map(lambda *x: np.stack(x), *models)
        Q, QD, QDD = (rng.normal(size=(len(models), nb)) for _ in range(3))
        FX = rng.normal(size=(len(models), nb, 6))
        tau = np.asarray(batched_rnea(stacked, Q, QD, QDD, np.zeros_like(FX)))
        tau_fx = np.asarray(batched_rnea(stacked, Q, QD, QDD, FX))
        Ms = np.asarray(batched_crba(stacked, Q))
        e = np.zeros(5)
        for k, m in enumerate(models):
            pm = peers.to_pinocchio(m)
            e[0] = max(e[0], np.abs(tau[k] - peers.pinocchio_rnea(pm, Q[k], QD[k], QDD[k])).max())
            e[1] = max(
                e[1], np.abs(tau_fx[k] - peers.pinocchio_rnea(pm, Q[k], QD[k], QDD[k], FX[k])).max()
            )
            e[2] = max(e[2], np.abs(Ms[k] - peers.pinocchio_crba(pm, Q[k])).max())
            e[3] = max(e[3], np.abs(tau[k] - peers.mujoco_inverse(m, Q[k], QD[k], QDD[k])).max())
        # jit(vmap) against the eager single call, on the first design (eager op-by-op
        # dispatch is slow: small trees only)
        if nb <= 6:
            e[4] = np.abs(tau[0] - np.asarray(jk.rnea(models[0], Q[0], QD[0], QDD[0]))).max()
        rows["nb"].append(nb)
        rows["topology"].append(t)
        rows["folded"].append(int(folded))
        for k, v in zip((*CHECKS, "vmap_loop"), e):
            rows[k].append(v)
    write_csv(out / "errors.csv", rows, fmt="%.6g")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nbs = np.asarray(rows["nb"])
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, lab in CHECKS.items():
        v = np.asarray(rows[k])
        worst = [v[nbs == n].max() for n in sizes]
        ax.semilogy(list(sizes), np.maximum(worst, 1e-17), "o-", label=lab)
    ax.axhline(1e-9, color="k", ls="--", lw=0.8, label="acceptance 1e-9")
    ax.set_xlabel("bodies in the tree")
    ax.set_ylabel("worst absolute error (N m, N)")
    ax.set_title("jaxkin vs peers on random trees, float64")
    ax.legend(fontsize=8)
    figure(out / "errors_vs_size.png", fig)

    n_designs = cfg.max_bodies * (cfg.topologies_per_size * cfg.designs_per_topology + 1)
    summary = {f"max_abs_err_{k}": float(np.max(rows[k])) for k in CHECKS}
    summary["max_abs_err_vmap_vs_eager"] = float(np.max(rows["vmap_loop"]))
    summary["n_trees"] = n_designs
    worst_pin = max(summary[f"max_abs_err_{k}"] for k in CHECKS if k != "rnea_mujoco")
    summary["all_within_tolerance"] = bool(
        worst_pin < 1e-9 and summary["max_abs_err_rnea_mujoco"] < 1e-8
    )
    lines = [
        f"{n_designs} random kinematic trees of 1 to {cfg.max_bodies} bodies "
        f"({cfg.topologies_per_size} topologies per size x {cfg.designs_per_topology} random designs, "
        "plus one tree with coordinate axes per size for the folded path), one random state each: "
        "jaxkin against Pinocchio (`rnea`, `rnea` with external forces, `crba`) and against "
        "MuJoCo's `mj_inverse` on the MJCF written by `jaxkin.export.to_mjcf`. Command: "
        "`python -m experiments run rnea_validation`.",
        "",
        "| check | worst abs. error | acceptance |",
        "|---|---|---|",
    ]
    for k, lab in CHECKS.items():
        acc = "1e-8" if k == "rnea_mujoco" else "1e-9"
        lines.append(f"| {lab} | {summary[f'max_abs_err_{k}']:.2e} | {acc} |")
    lines.append(f"| jit(vmap) vs eager | {summary['max_abs_err_vmap_vs_eager']:.2e} | 1e-12 |")
    (out / "notes.md").write_text("\n".join(lines) + "\n")
    return summary

"""Study ``rnea_validation``: jaxkin's RNEA, RNEA with external forces and CRBA against
Pinocchio, and RNEA against MuJoCo's ``mj_inverse`` on the exported MJCF, on random trees.

Random trees: random parents, joint kinds (25 % prismatic), axes, placements, masses and
inertias (solid ellipsoids). For each size a few random topologies are drawn; each topology gets
many random designs (axes, placements, inertias), stacked into one batched Model so that jaxkin
evaluates them under ``jit(vmap)`` with one compilation per topology (generic axes). One more
tree per size keeps coordinate axes and exercises the structure-folded path.

Each topology is used twice. Numbered depth-first (each subtree contiguous, as Pinocchio's CRBA
requires), its designs are checked against Pinocchio and MuJoCo. With the random numbering of
the same draw (``random_tree(..., depth_first=False)``: every parent before its child, subtrees
not contiguous in general), its designs are checked against MuJoCo only, through the dof map
(MuJoCo numbers its dofs depth-first); the notes count how many of those trees are not
depth-first. The jit(vmap) result is compared with the eager single call on the first design of
the depth-first trees of up to ``EAGER_MAX_BODIES`` bodies (eager op-by-op dispatch is slow);
the other rows of ``errors.csv`` leave that column empty (NaN).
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
    "rnea_mujoco_random_numbering": "RNEA vs MuJoCo mj_inverse, randomly numbered trees",
}
# acceptance of each check (absolute, N m / N / kg m^2)
ACCEPT = {k: 1e-8 if k.startswith("rnea_mujoco") else 1e-9 for k in CHECKS}
ACCEPT_VMAP_VS_EAGER = 1e-12
# the eager single call is compared with jit(vmap) on trees of up to this many bodies
EAGER_MAX_BODIES = 6


def is_depth_first(parents) -> bool:
    """Whether every subtree is a contiguous range of body indices starting at its root.

    Args:
        parents: parent index of each body (-1 for a root), every parent before its child.
    """
    nb = len(parents)
    for i in range(nb):
        # the subtree of i is i and the bodies after it up to the first one outside it
        j = i + 1
        inside = {i}
        while j < nb and parents[j] in inside:
            inside.add(j)
            j += 1
        if any(parents[m] in inside for m in range(j, nb)):
            return False
    return True


@study("rnea_validation", Config)
def run(cfg: Config, out: Path) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)

    import jaxkin as jk
    from experiments import peers
    from jaxkin.testing import random_tree

    rng = np.random.default_rng(cfg.seed)
    rng_r = np.random.default_rng([cfg.seed, 1])  # the randomly numbered trees' states
    rows = {k: [] for k in ("nb", "topology", "folded", "random_numbering_depth_first", *CHECKS)}
    rows["vmap_loop"] = []
    sizes = range(1, cfg.max_bodies + 1)
    batched_rnea = jax.jit(jax.vmap(jk.rnea, in_axes=(0, 0, 0, 0, 0)))
    batched_crba = jax.jit(jax.vmap(jk.mass_matrix, in_axes=(0, 0)))

    def designs(base_seed, nb, folded, depth_first):
        """The random designs of one topology (depth-first or randomly numbered), stacked."""
        proto = random_tree(base_seed, nb, depth_first=depth_first)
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
        return proto, models, jax.tree_util.tree_map(lambda *x: np.stack(x), *models)

    jobs = [(nb, t) for nb in sizes for t in range(cfg.topologies_per_size + 1)]
    for nb, t in progress(jobs, desc="rnea_validation"):
        base_seed = cfg.seed * 1_000_003 + nb * 1000 + t
        folded = t == cfg.topologies_per_size  # the last one: coordinate axes, folded path
        _, models, stacked = designs(base_seed, nb, folded, depth_first=True)
        Q, QD, QDD = (rng.normal(size=(len(models), nb)) for _ in range(3))
        FX = rng.normal(size=(len(models), nb, 6))
        tau = np.asarray(batched_rnea(stacked, Q, QD, QDD, np.zeros_like(FX)))
        tau_fx = np.asarray(batched_rnea(stacked, Q, QD, QDD, FX))
        Ms = np.asarray(batched_crba(stacked, Q))
        e = dict.fromkeys(CHECKS, 0.0)
        for k, m in enumerate(models):
            pm = peers.to_pinocchio(m)
            e["rnea_pin"] = max(
                e["rnea_pin"], np.abs(tau[k] - peers.pinocchio_rnea(pm, Q[k], QD[k], QDD[k])).max()
            )
            e["rnea_fext_pin"] = max(
                e["rnea_fext_pin"],
                np.abs(tau_fx[k] - peers.pinocchio_rnea(pm, Q[k], QD[k], QDD[k], FX[k])).max(),
            )
            e["crba_pin"] = max(e["crba_pin"], np.abs(Ms[k] - peers.pinocchio_crba(pm, Q[k])).max())
            e["rnea_mujoco"] = max(
                e["rnea_mujoco"],
                np.abs(tau[k] - peers.mujoco_inverse(m, Q[k], QD[k], QDD[k])).max(),
            )
        # jit(vmap) against the eager single call, on the first design (small trees only)
        vmap_loop = np.nan
        if nb <= EAGER_MAX_BODIES:
            vmap_loop = np.abs(tau[0] - np.asarray(jk.rnea(models[0], Q[0], QD[0], QDD[0]))).max()
        # the same draw randomly numbered, against MuJoCo through its dof map (own states)
        proto_r, models_r, stacked_r = designs(base_seed, nb, folded, depth_first=False)
        Qr, QDr, QDDr = (rng_r.normal(size=(len(models_r), nb)) for _ in range(3))
        tau_r = np.asarray(batched_rnea(stacked_r, Qr, QDr, QDDr, np.zeros((len(models_r), nb, 6))))
        for k, m in enumerate(models_r):
            e["rnea_mujoco_random_numbering"] = max(
                e["rnea_mujoco_random_numbering"],
                np.abs(tau_r[k] - peers.mujoco_inverse(m, Qr[k], QDr[k], QDDr[k])).max(),
            )
        rows["nb"].append(nb)
        rows["topology"].append(t)
        rows["folded"].append(int(folded))
        rows["random_numbering_depth_first"].append(int(is_depth_first(proto_r.parents)))
        for k, v in e.items():
            rows[k].append(v)
        rows["vmap_loop"].append(vmap_loop)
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

    n_topologies = cfg.max_bodies * (cfg.topologies_per_size + 1)
    n_designs = cfg.max_bodies * (cfg.topologies_per_size * cfg.designs_per_topology + 1)
    summary = {f"max_abs_err_{k}": float(np.max(rows[k])) for k in CHECKS}
    vl = np.asarray(rows["vmap_loop"], float)
    n_eager = int(np.sum(np.isfinite(vl)))
    if n_eager:
        summary["max_abs_err_vmap_vs_eager"] = float(np.nanmax(vl))
    summary["n_trees_vmap_vs_eager"] = n_eager
    summary["n_trees"] = n_designs
    summary["n_trees_random_numbering"] = n_designs
    n_not_df = int(n_topologies - np.sum(rows["random_numbering_depth_first"]))
    summary["n_topologies_random_numbering_not_depth_first"] = n_not_df
    summary["all_within_tolerance"] = bool(
        all(summary[f"max_abs_err_{k}"] < ACCEPT[k] for k in CHECKS)
        and (not n_eager or summary["max_abs_err_vmap_vs_eager"] < ACCEPT_VMAP_VS_EAGER)
    )
    lines = [
        f"{n_designs} random kinematic trees of 1 to {cfg.max_bodies} bodies "
        f"({cfg.topologies_per_size} topologies per size x {cfg.designs_per_topology} random designs, "
        "plus one tree with coordinate axes per size for the folded path), numbered depth-first, "
        "one random state each: jaxkin against Pinocchio (`rnea`, `rnea` with external forces, "
        "`crba`) and against MuJoCo's `mj_inverse` on the MJCF written by "
        f"`jaxkin.export.to_mjcf`. The same {n_designs} draws with their random numbering "
        f"(every parent before its child; {n_not_df} of the {n_topologies} topologies are not "
        "depth-first, the others are too small or happened to be) against MuJoCo only, through "
        "its dof map. Command: `python -m experiments run rnea_validation`.",
        "",
        "| check | worst abs. error | acceptance |",
        "|---|---|---|",
    ]
    for k, lab in CHECKS.items():
        lines.append(f"| {lab} | {summary[f'max_abs_err_{k}']:.2e} | {ACCEPT[k]:.0e} |")
    if n_eager:
        lines.append(
            f"| jit(vmap) vs eager | {summary['max_abs_err_vmap_vs_eager']:.2e} | "
            f"{ACCEPT_VMAP_VS_EAGER:.0e} |"
        )
    lines += [
        "",
        f"jit(vmap) against the eager single call: on the first design of each depth-first "
        f"topology of up to {EAGER_MAX_BODIES} bodies ({n_eager} trees; eager op-by-op dispatch "
        "is slow), not on the larger trees, whose `vmap_loop` column in `errors.csv` is empty "
        "(nan).",
    ]
    (out / "notes.md").write_text("\n".join(lines) + "\n")
    return summary

"""Random kinematic trees and states for tests, validation studies and benchmarks."""

from __future__ import annotations

import re

import numpy as np

from jaxkin.model import Body, Joint, Model

__all__ = ["random_tree", "random_rotation", "concurrent_lapack_pairs", "concurrent_lapack_calls"]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_tree(
    seed: int | np.random.Generator,
    nb: int,
    p_prismatic: float = 0.25,
    p_coordinate_axis: float = 0.4,
    chain: bool = False,
    gravity=(0.0, 0.0, -9.81),
    depth_first: bool = True,
    parents: tuple | None = None,
    kinds: tuple | None = None,
    **kw,
) -> Model:
    """A random tree: random parents, joint kinds, axes, placements, masses and inertias.

    Args:
        seed: int or numpy Generator.
        nb: number of bodies.
        p_prismatic: probability of a prismatic joint.
        p_coordinate_axis: probability that an axis is +-x, +-y or +-z (exercises the folded path).
        chain: a serial chain instead of a random tree.
        depth_first: number the bodies in depth-first order (each subtree contiguous), as
            Pinocchio's CRBA and MuJoCo's dof order assume; False keeps random numbering.
        parents, kinds: a fixed topology (then only the numbers are random), e.g. to stack
            many random designs of one topology and vmap over them with one compilation.
    """
    if not isinstance(seed, np.random.Generator) and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ValueError(f"seed must be an int >= 0 or a numpy Generator, got {seed!r}")
    if isinstance(nb, bool) or not isinstance(nb, int | np.integer) or nb < 1:
        raise ValueError(f"nb must be an int >= 1 (number of bodies), got {nb!r}")
    for name, v in (("p_prismatic", p_prismatic), ("p_coordinate_axis", p_coordinate_axis)):
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise ValueError(f"{name} must be a probability in [0, 1], got {v!r}")
        if not 0.0 <= float(v) <= 1.0:
            raise ValueError(f"{name} must be a probability in [0, 1], got {v!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    raw_parents = [i - 1 if chain else int(rng.integers(-1, i)) for i in range(nb)]
    if parents is not None:
        raw_parents = list(parents)
        depth_first = False
    order = list(range(nb))
    if depth_first:
        kids = {i: [j for j in range(nb) if raw_parents[j] == i] for i in range(-1, nb)}
        order, stack = [], list(reversed(kids[-1]))
        while stack:
            i = stack.pop()
            order.append(i)
            stack.extend(reversed(kids[i]))
    new_index = {old: new for new, old in enumerate(order)}
    joints, bodies = [], []
    for i in range(nb):
        rp = raw_parents[order[i]]
        parent = -1 if rp < 0 else new_index[rp]
        kind = "prismatic" if rng.random() < p_prismatic else "revolute"
        if kinds is not None:
            kind = kinds[i]
        if rng.random() < p_coordinate_axis:
            axis = np.zeros(3)
            axis[rng.integers(3)] = rng.choice([-1.0, 1.0])
        else:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
        rotation = None if rng.random() < 0.3 else random_rotation(rng)
        joints.append(
            Joint(kind, axis, parent=parent, origin=rng.uniform(-0.5, 0.5, 3), rotation=rotation)
        )
        # a solid ellipsoid: physical principal moments (triangle inequality holds)
        mass = float(rng.uniform(0.5, 5.0))
        a, b, c = rng.uniform(0.05, 0.4, 3)
        principal = mass / 5.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        Rb = random_rotation(rng)
        inertia = Rb @ np.diag(principal) @ Rb.T
        bodies.append(Body(mass=mass, com=rng.uniform(-0.2, 0.2, 3), inertia=inertia))
    return Model.from_tree(joints, bodies, gravity=gravity, **kw)


# -- the XLA:CPU batched-LAPACK deadlock (jaxlib 0.10.x) ------------------------------------------

_COMP_RE = re.compile(r"^(?:ENTRY\s+)?%?([\w.\-]+)\s.*\{\s*$")
_INSTR_RE = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(.*)$")
_CALLED_RE = re.compile(
    r"\b(?:calls|to_apply|body|condition|branch_computations|true_computation|"
    r"false_computation)=\{?([^}\s]+(?:,\s*%?[\w.\-]+)*)\}?"
)
_LAPACK_RE = re.compile(r'custom_call_target="(lapack_\w+)"')


def _hlo_computations(text: str) -> dict:
    """{computation: {instruction: (rhs text)}} of an HLO module's text."""
    comps: dict = {}
    cur = None
    for line in text.splitlines():
        if cur is None:
            m = _COMP_RE.match(line)
            if m and "=" not in line.split("{")[0].split("->")[0].split("(")[0]:
                cur = m.group(1)
                comps[cur] = {}
            continue
        if line.strip() == "}":
            cur = None
            continue
        m = _INSTR_RE.match(line)
        if m:
            comps[cur][m.group(1)] = m.group(2)
    return comps


def concurrent_lapack_pairs(hlo_text: str) -> list[tuple[str, str, str]]:
    """Pairs of LAPACK custom calls that XLA:CPU may run at the same time.

    jaxlib 0.10's batched LAPACK kernels (``lapack_*_ffi``) split their batch into tasks on XLA's
    intra-op thread pool and block their own worker until the tasks finish; two such calls that
    the thunk executor runs concurrently can occupy every worker and deadlock the process (see
    ``tests/test_reliability/lapack_deadlock.py``). Two calls can run concurrently when they sit in
    the same computation and neither depends on the other (``lax.optimization_barrier`` does not
    order them: XLA:CPU removes it before scheduling). An instruction that calls a computation
    (a while loop, a conditional, a call) counts as a LAPACK call when that computation holds one.

    Args:
        hlo_text: the text of a compiled module (``jax.jit(f).lower(*args).compile().as_text()``).

    Returns:
        ``[(computation, call_a, call_b), ...]``: every unordered pair, empty when none.
    """
    if not isinstance(hlo_text, str):
        raise ValueError(f"hlo_text must be the text of an HLO module (str), got {type(hlo_text)}")
    comps = _hlo_computations(hlo_text)

    def called(rhs):
        out = []
        for m in _CALLED_RE.finditer(rhs):
            out += [c.strip().lstrip("%") for c in m.group(1).split(",")]
        return [c for c in out if c in comps]

    holds: dict = {}

    def comp_holds(c, seen=()):
        if c not in holds:
            if c in seen:
                return False
            holds[c] = any(
                _LAPACK_RE.search(rhs) or any(comp_holds(s, seen + (c,)) for s in called(rhs))
                for rhs in comps[c].values()
            )
        return holds[c]

    pairs = []
    for c, instrs in comps.items():
        names = set(instrs)
        deps = {
            i: {t for t in re.findall(r"%([\w.\-]+)", rhs) if t in names and t != i}
            for i, rhs in instrs.items()
        }
        hot = [
            i
            for i, rhs in instrs.items()
            if _LAPACK_RE.search(rhs) or any(comp_holds(s) for s in called(rhs))
        ]
        if len(hot) < 2:
            continue
        anc: dict = {}

        def ancestors(i):
            if i not in anc:
                stack, seen = list(deps[i]), set()
                while stack:
                    j = stack.pop()
                    if j not in seen:
                        seen.add(j)
                        stack.extend(deps[j])
                anc[i] = seen
            return anc[i]

        for a_i, a in enumerate(hot):
            for b in hot[a_i + 1 :]:
                if a not in ancestors(b) and b not in ancestors(a):
                    pairs.append((c, a, b))
    return pairs


def concurrent_lapack_calls(fn, *args, **kwargs) -> list[tuple[str, str, str]]:
    """``concurrent_lapack_pairs`` of ``jax.jit(fn)`` compiled for ``args`` (see there)."""
    import jax

    text = jax.jit(fn).lower(*args, **kwargs).compile().as_text()
    return concurrent_lapack_pairs(text)

"""Mutated copies of the shipped study configs (experiments/configs/*.toml) and how the runner
answers them: every mutation either loads (a value the config accepts) or raises a one-line
``ValueError`` naming the mutated key path (or the file, for a file that does not parse).

Used by ``test_config_fuzz.py`` and ``experiments/reliability.py``.
"""

from __future__ import annotations

import collections
import math
from pathlib import Path

import tomli_w

from experiments import runner

RESERVED = set(runner.RESERVED_KEYS)


def _wrong_type(v):
    """A TOML value of another type than ``v``."""
    if isinstance(v, bool):
        return "yes"
    if isinstance(v, int | float):
        return "abc"
    if isinstance(v, str):
        return 3
    if isinstance(v, list):
        return 1.5
    if isinstance(v, dict):
        return 7
    return None


def _bad_values(v):
    """Value mutations of the same type: out-of-range, non-finite, empty."""
    if isinstance(v, bool):
        return []
    if isinstance(v, int):
        return [-1, 0, -(10**9)]
    if isinstance(v, float):
        return [math.nan, math.inf, -abs(v) - 1.0, 0.0]
    if isinstance(v, str):
        return ["", "no_such_option"]
    if isinstance(v, list):
        return [[]]
    return []


def mutations(raw: dict):
    """(kind, key path, mutated raw) for one config's table."""
    yield "value", "study", {**raw, "study": "no_such_study"}
    for section, table in (("", raw), ("smoke.", raw.get("smoke", {}))):
        for k, v in table.items():
            if not section and k in RESERVED:
                continue
            path = section + k

            def put(value, key=k, k=k, table=table, section=section):
                tbl = {kk: vv for kk, vv in table.items() if kk != k}
                tbl[key] = value
                return {**raw, "smoke": tbl} if section else tbl

            yield "key", path + "_typo", put(v, k + "_typo")
            wt = _wrong_type(v)
            if wt is not None:
                yield "type", path, put(wt)
            for bad in _bad_values(v):
                yield (
                    "nonfinite" if isinstance(bad, float) and not math.isfinite(bad) else "value",
                    path,
                    put(bad),
                )


def _classify(kind, path, exc) -> str:
    if exc is None:
        return "loaded"
    if not isinstance(exc, ValueError):
        return f"FAIL {type(exc).__name__}: {exc}"
    msg = str(exc)
    if "\n" in msg:
        return f"FAIL multi-line ValueError: {msg!r}"
    leaf = path.split(".")[-1]
    if repr(path) in msg or f"'{leaf}" in msg or leaf in msg:
        return "ValueError naming the key"
    return f"FAIL ValueError not naming {path!r}: {msg}"


def campaign(work: Path, configs=None) -> dict:
    """Load every mutation of every shipped config (smoke and full); the outcomes by class."""
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    counts = collections.Counter()
    by_kind = collections.Counter()
    accepted_values = []
    failures = []
    n = 0
    for cfg_path in sorted(configs or runner.CONFIG_DIR.glob("*.toml")):
        raw = runner.read_toml(cfg_path)
        for i, (kind, path, new) in enumerate(mutations(raw)):
            f = work / f"{cfg_path.stem}_{i}.toml"
            try:
                f.write_text(tomli_w.dumps(new))
            except (TypeError, ValueError):  # not expressible in TOML (e.g. a None)
                continue
            for smoke in (False, True):
                if path.startswith("smoke.") and not smoke:
                    continue
                if smoke and path.split("_typo")[0] in raw.get("smoke", {}):
                    continue  # the [smoke] table overrides the mutated top-level value
                n += 1
                exc = None
                try:
                    runner.load(str(f), smoke=smoke)
                except Exception as e:  # noqa: BLE001 - classified below
                    exc = e
                out = _classify(kind, path, exc)
                if kind in ("key", "type", "nonfinite") and out == "loaded":
                    # a renamed key, a wrong type or NaN/inf must never load; a smoke-only
                    # mutation loads in the full run (smoke=False) only, which is skipped
                    out = f"FAIL {kind} mutation of {path!r} loaded"
                if out == "loaded":
                    accepted_values.append(f"{cfg_path.stem}:{path}={new_value(new, path)!r}")
                counts[out if not out.startswith("FAIL") else "FAIL"] += 1
                by_kind[kind] += 1
                if out.startswith("FAIL"):
                    failures.append(f"{cfg_path.name} {kind} {path}: {out}")
    return {
        "configs": len(list(configs or runner.CONFIG_DIR.glob("*.toml"))),
        "mutations_loaded": n,
        "by_kind": dict(by_kind),
        "outcomes": dict(counts),
        "value_mutations_accepted": len(accepted_values),
        "accepted_examples": accepted_values[:20],
        "failures": failures,
    }


def new_value(raw: dict, path: str):
    if path.startswith("smoke."):
        return raw.get("smoke", {}).get(path[6:])
    return raw.get(path)

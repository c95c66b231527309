"""The experiment runner: configs, registry, outputs, report.

A study is a function ``run(cfg, out: pathlib.Path) -> dict`` of a frozen dataclass config,
registered with the :func:`study` decorator::

    @dataclasses.dataclass(frozen=True)
    class Config:
        n: int = 100
        fc_hz: float = 6.0

    @study("my_study", Config)
    def run(cfg: Config, out: Path) -> dict:
        ...
        return {"rms_error_Nm": 0.1}          # written to out/summary.json

The config file ``experiments/configs/<study>.toml`` names the study (``study = "my_study"``),
may override any field at top level, and has a ``[smoke]`` table of overrides for CI-sized runs.
An unknown key, a value of the wrong type, or a value that the config's ``validate()`` rejects
stops the run with a ``ValueError`` naming it (its key path, e.g. ``smoke.n_steps``). Besides
``summary.json`` a study writes CSV tables, PNG figures and optionally ``notes.md`` (a Markdown
fragment the report includes verbatim).

Every file the runner writes (``summary.json``, CSV, PNG, ``config.toml``, ``REPORT.md``,
``timings.json``) is written atomically (a temporary file beside it, then ``os.replace``; see
:func:`write_text`, which studies use for ``notes.md``), and :func:`run_study` removes a study's
old ``summary.json`` before it runs and writes the new one last: ``summary.json`` is the marker
of a finished run, so an interrupted run never leaves a half-written or stale summary (and the
report skips a folder without one). An unwritable output folder stops the run with a one-line
``ValueError`` naming the folder.
"""

from __future__ import annotations

import dataclasses
import faulthandler
import importlib
import json
import math
import os
import sys
import time
import tomllib
import types
import typing
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

CONFIG_DIR = Path(__file__).parent / "configs"
RESERVED_KEYS = ("study", "module", "smoke", "description", "expected_s", "long")

_REGISTRY: dict[str, tuple[type, Callable]] = {}


def compile_cache_dir() -> Path | None:
    """The folder of JAX's persistent compilation cache for study runs (None: disabled).

    ``$JAXKIN_JAX_CACHE`` if set (``off`` disables it), else ``$XDG_CACHE_HOME/jaxkin/jax``
    (``~/.cache/jaxkin/jax``): the folder the test suite uses. Entries are keyed by the
    computation, the JAX/XLA version and the XLA flags.
    """
    env = os.environ.get("JAXKIN_JAX_CACHE")
    if env:
        return None if env.lower() == "off" else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxkin" / "jax"


def enable_compile_cache() -> Path | None:
    """Turn on JAX's persistent compilation cache in :func:`compile_cache_dir` for this process.

    The ``run`` command calls it (an application's choice; importing jaxkin never changes JAX's
    configuration), so a second ``make demo`` loads the compiled programs of the first instead
    of compiling them again. Not for ``benchmarks``, whose compile times would then measure
    cache loads. Returns the folder, or None when disabled or not writable.
    """
    folder = compile_cache_dir()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", str(folder))
    # only programs that took >= 1 s to compile (JAX's default): with every small program
    # written, a first make demo's compile-bound studies ran 20-40 % slower than without a
    # cache (2026-12-24: rnea_validation 128 -> 184 s, redundant_arm 316 -> 392 s, most likely
    # the writes), for little gain on a second run
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return folder


def study(name: str, config_cls: type):
    """Register ``run(cfg, out) -> dict`` as the study ``name`` with config dataclass ``config_cls``."""
    if not dataclasses.is_dataclass(config_cls):
        raise ValueError(f"config_cls of study {name!r} must be a dataclass")

    def deco(fn):
        _REGISTRY[name] = (config_cls, fn)
        fn.study_name = name
        fn.config_cls = config_cls
        return fn

    return deco


# ----------------------------------------------------------------------------- configs


def _check_type(name: str, value, typ):
    """Coerce and check a TOML value against a dataclass field type; raise ValueError naming it."""
    origin = typing.get_origin(typ)
    if typ is typing.Any:
        return value
    if origin in (typing.Union, types.UnionType):
        errors = []
        for t in typing.get_args(typ):
            if t is type(None):
                if value is None:
                    return None
                continue
            try:
                return _check_type(name, value, t)
            except ValueError as e:
                errors.append(str(e))
        raise ValueError(f"config key {name!r}: {value!r} matches none of {typ}")
    if typ is bool:
        if not isinstance(value, bool):
            raise ValueError(f"config key {name!r} must be true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"config key {name!r} must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"config key {name!r} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"config key {name!r} must be a finite number, got {value!r}")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise ValueError(f"config key {name!r} must be a string, got {value!r}")
        return value
    if typ is dict or origin is dict:
        if not isinstance(value, dict):
            raise ValueError(f"config key {name!r} must be a table, got {value!r}")
        return value
    if origin is typing.Literal:
        allowed = typing.get_args(typ)
        if value not in allowed or type(value) is not type(allowed[0]):
            raise ValueError(f"config key {name!r} must be one of {allowed!r}, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ValueError(f"config key {name!r} must be a list, got {value!r}")
        args = typing.get_args(typ)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ValueError(
                    f"config key {name!r} must have {len(args)} entries, got {value!r}"
                )
            return tuple(
                _check_type(f"{name}[{i}]", v, t) for i, (v, t) in enumerate(zip(value, args))
            )
        elt = args[0] if args else typing.Any
        out = [_check_type(f"{name}[{i}]", v, elt) for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    return value


def make_config(config_cls: type, overrides: dict, where: str = "config", paths=None):
    """Build ``config_cls`` from ``overrides``; unknown keys and bad values raise ValueError.

    ``paths`` maps a key to the key path named in the error (e.g. ``smoke.n``; default the key).
    """
    hints = typing.get_type_hints(config_cls)
    fields = {f.name for f in dataclasses.fields(config_cls)}
    paths = paths or {}
    kwargs = {}
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(
                f"{where}: unknown config key {paths.get(key, key)!r}; "
                f"allowed: {', '.join(sorted(fields))}"
            )
        try:
            kwargs[key] = _check_type(paths.get(key, key), value, hints[key])
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None
    cfg = config_cls(**kwargs)
    validate = getattr(cfg, "validate", None)
    if callable(validate):
        validate()
    return cfg


def config_path(name_or_path: str) -> Path | None:
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        return p
    p = CONFIG_DIR / f"{name_or_path}.toml"
    return p if p.exists() else None


def read_toml(path: Path) -> dict:
    """The TOML file's table; ``ValueError`` naming the file (and line) if it does not parse."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not valid TOML (not UTF-8 at byte {e.start})") from None


def list_studies() -> list[str]:
    """Study names from the config directory (no module is imported)."""
    names = []
    for p in sorted(CONFIG_DIR.glob("*.toml")):
        names.append(read_toml(p).get("study", p.stem))
    return names


def _import_study(name: str, module: str | None = None):
    if module is not None and not (isinstance(module, str) and module.isidentifier()):
        raise ValueError(
            f"config key 'module' must name a module of experiments/ (a Python identifier), "
            f"got {module!r}"
        )
    if name in _REGISTRY:
        return _REGISTRY[name]
    candidates = [module] if module else [name, name.split("_")[0]]
    errors = []
    for mod in candidates:
        target = f"experiments.{mod}"
        try:
            importlib.import_module(target)
        except ModuleNotFoundError as e:
            # the study's module itself (or a package on its dotted path) is missing; a
            # missing dependency inside an existing module is re-raised
            if e.name is None or not (target == e.name or target.startswith(e.name + ".")):
                raise
            errors.append(str(e))
        if name in _REGISTRY:
            return _REGISTRY[name]
    known = ", ".join(list_studies())
    raise ValueError(f"unknown study {name!r}; known studies: {known}")


def load(name_or_path: str, smoke: bool = False, overrides: dict | None = None):
    """Resolve a study name or a TOML file into ``(name, cfg, run_fn, raw_config)``."""
    path = config_path(name_or_path)
    raw: dict = {}
    if path is not None:
        raw = read_toml(path)
        name = raw.get("study")
        if name is None:
            raise ValueError(f"{path}: missing top-level key 'study'")
        if not isinstance(name, str):
            raise ValueError(f"{path}: key 'study' must be a string, got {name!r}")
        for key in ("smoke",):
            if not isinstance(raw.get(key, {}), dict):
                raise ValueError(f"{path}: [{key}] must be a table, got {raw[key]!r}")
        if not isinstance(raw.get("module", ""), str):
            raise ValueError(f"{path}: key 'module' must be a string, got {raw['module']!r}")
        # a user file may override a shipped config: start from the shipped one
        shipped = CONFIG_DIR / f"{name}.toml"
        if shipped.exists() and shipped.resolve() != path.resolve():
            base = read_toml(shipped)
            smoke_tbl = {**base.get("smoke", {}), **raw.get("smoke", {})}
            raw = {**base, **raw, "smoke": smoke_tbl}
    else:
        name = name_or_path
    config_cls, fn = _import_study(name, raw.get("module"))
    values = {k: v for k, v in raw.items() if k not in RESERVED_KEYS}
    paths = {}
    if smoke:
        smoke_tbl = raw.get("smoke", {})
        if not isinstance(smoke_tbl, dict):
            raise ValueError(f"config of {name!r}: [smoke] must be a table")
        values.update(smoke_tbl)
        paths.update({k: f"smoke.{k}" for k in smoke_tbl})
    if overrides:
        values.update(overrides)
        paths.update({k: k for k in overrides})
    where = f"config of study {name!r}" + (f" ({path})" if path is not None else "")
    cfg = make_config(config_cls, values, where=where, paths=paths)
    return name, cfg, fn, raw


# ----------------------------------------------------------------------------- outputs


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if hasattr(v, "shape") and getattr(v, "shape", None) == ():
        v = v.item()
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def _tmp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def _replace_from_tmp(path: Path, write) -> Path:
    """``write(tmp)`` then ``os.replace(tmp, path)``: readers see the old file or the new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_name(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically (a temporary file beside it, then ``os.replace``)."""
    return _replace_from_tmp(path, lambda tmp: tmp.write_text(text))


def write_summary(out: Path, summary: dict) -> Path:
    """Write ``summary.json`` atomically: a flat object of named scalars (non-finite: null)."""
    text = json.dumps(_jsonable(summary), indent=2, sort_keys=True) + "\n"
    return write_text(Path(out) / "summary.json", text)


def write_csv(path: Path, columns: dict[str, Iterable], fmt: str = "%.10g") -> Path:
    """Write equal-length columns to a CSV with a header line."""
    names = list(columns)
    arrays = [np.asarray(columns[n]) for n in names]
    n = {a.shape[0] for a in arrays}
    if len(n) != 1:
        raise ValueError(f"columns of {path.name} differ in length: {[a.shape for a in arrays]}")
    if all(a.dtype.kind in "biuf" for a in arrays):
        data = np.column_stack([a.astype(float) for a in arrays])
        return _replace_from_tmp(
            path,
            lambda tmp: np.savetxt(
                tmp, data, delimiter=",", header=",".join(names), comments="", fmt=fmt
            ),
        )

    # text columns (labels) beside numbers: one formatted row at a time
    def cell(v):
        if isinstance(v, str | np.str_):
            return '"' + str(v).replace('"', '""') + '"'
        return fmt % float(v)

    lines = [",".join(names)] + [",".join(cell(a[i]) for a in arrays) for i in range(n.pop())]
    return write_text(path, "\n".join(lines) + "\n")


def write_config(out: Path, name: str, cfg) -> Path:
    import tomli_w

    d = {"study": name}
    for k, v in dataclasses.asdict(cfg).items():
        if v is None:
            continue
        d[k] = list(v) if isinstance(v, tuple) else v
    return write_text(out / "config.toml", tomli_w.dumps(d))


def figure(path: Path, fig) -> Path:
    """Save a matplotlib figure as PNG and close it."""
    import matplotlib.pyplot as plt

    try:
        return _replace_from_tmp(
            path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        )
    finally:
        plt.close(fig)


def progress(iterable, desc: str = "", total: int | None = None, **kw):
    """A tqdm progress bar on stderr (quiet when stderr is not a terminal and CI is set)."""
    from tqdm.auto import tqdm

    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, leave=False, **kw)


def check_writable(folder: Path) -> Path:
    """Create ``folder`` and a probe file in it; ``ValueError`` naming the folder if it fails."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = _tmp_name(folder / "write_probe")
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ValueError(
            f"output folder {folder} is not writable ({e.strerror or e}); pick another --out"
        ) from None
    return folder


def _fd_stream():
    """A stream with a real file descriptor for faulthandler (sys.stderr, else the original)."""
    for f in (sys.stderr, sys.__stderr__):
        try:
            f.fileno()
            return f
        except (AttributeError, OSError, ValueError):
            continue
    raise ValueError("time_limit_s needs a stderr with a file descriptor")


def run_study(
    name_or_path: str,
    out_root: Path,
    smoke: bool = False,
    overrides=None,
    time_limit_s: float | None = None,
) -> dict:
    """Load the config, run the study in ``out_root/<study>``, write its summary last.

    ``time_limit_s`` (seconds, > 0) ends the process if the study runs longer: every thread's
    stack is printed and the process exits with status 1 (``faulthandler`` runs its own C thread,
    so this also ends a hang inside XLA's native code, where no Python exception can be raised).
    Nothing half-written is left: ``summary.json`` is only written at the end.

    Raises:
        ValueError: a bad config (naming the key path), an unwritable output folder, or a
            ``time_limit_s`` that is not a number > 0.
    """
    if time_limit_s is not None:
        if isinstance(time_limit_s, bool) or not isinstance(time_limit_s, int | float):
            raise ValueError(f"time_limit_s must be a number of seconds > 0, got {time_limit_s!r}")
        if not (math.isfinite(time_limit_s) and time_limit_s > 0):
            raise ValueError(f"time_limit_s must be a number of seconds > 0, got {time_limit_s!r}")
    name, cfg, fn, _ = load(name_or_path, smoke=smoke, overrides=overrides)
    out = check_writable(Path(out_root) / name)
    (out / "summary.json").unlink(missing_ok=True)  # the marker of a finished run: written last
    write_config(out, name, cfg)
    t0 = time.perf_counter()
    print(f"[{name}] running{' (smoke)' if smoke else ''} -> {out}", file=sys.stderr, flush=True)
    if time_limit_s is not None:
        print(f"[{name}] time limit {time_limit_s:g} s", file=sys.stderr, flush=True)
        faulthandler.dump_traceback_later(time_limit_s, exit=True, file=_fd_stream())
    try:
        summary = fn(cfg, out) or {}
    finally:
        if time_limit_s is not None:
            faulthandler.cancel_dump_traceback_later()
    elapsed = time.perf_counter() - t0
    summary = dict(summary)
    summary.setdefault("wall_time_s", elapsed)
    write_summary(out, summary)
    record_timing(out_root, name, smoke, elapsed)
    print(f"[{name}] done in {elapsed:.1f} s", file=sys.stderr, flush=True)
    return summary


# ----------------------------------------------------------------------------- timings

TIMINGS = "timings.json"


def read_timings(out_root: Path) -> dict:
    """The wall times of earlier runs in ``out_root`` (``{"full": {study: s}, "smoke": {...}}``)."""
    p = Path(out_root) / TIMINGS
    try:
        d = json.loads(p.read_text())
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def record_timing(out_root: Path, name: str, smoke: bool, seconds: float) -> None:
    d = read_timings(out_root)
    d.setdefault("smoke" if smoke else "full", {})[name] = round(float(seconds), 1)
    write_text(Path(out_root) / TIMINGS, json.dumps(d, indent=2, sort_keys=True) + "\n")


def expected_seconds(name_or_path: str, out_root: Path, smoke: bool) -> tuple[float | None, str]:
    """A study's expected wall time and where the estimate comes from.

    The last run recorded in ``out_root/timings.json`` if there is one, else the config's
    ``expected_s`` (the full run's time measured on the project's 2-core machine; full runs only).
    """
    path = config_path(name_or_path)
    raw = read_toml(path) if path is not None else {}
    name = raw.get("study", name_or_path)
    last = read_timings(out_root).get("smoke" if smoke else "full", {}).get(name)
    if last is not None:
        return float(last), "last run here"
    if not smoke and raw.get("expected_s") is not None:
        exp = raw["expected_s"]
        if isinstance(exp, bool) or not isinstance(exp, int | float) or not exp >= 0:
            raise ValueError(f"{path}: key 'expected_s' must be a number >= 0, got {exp!r}")
        return float(exp), "measured on 2 cores"
    return None, ""


def long_note(name_or_path: str) -> str | None:
    """The config's ``long`` key: why the study must take long (printed before it starts)."""
    path = config_path(name_or_path)
    return read_toml(path).get("long") if path is not None else None


def fmt_duration(s: float | None) -> str:
    if s is None:
        return "unknown"
    s = float(s)
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.1f} min"


# ----------------------------------------------------------------------------- comparing runs

# keys that measure the machine, not the result: left out of a comparison
TIMING_KEY_PARTS = (
    "wall",
    "per_s",
    "compile",
    "elapsed",
    "time_s",
    "seconds",
    "speedup",
    "ratio_vs",
)


def is_timing_key(key: str) -> bool:
    return any(part in key for part in TIMING_KEY_PARTS)


def compare_summaries(before: dict, after: dict, rtol: float = 1e-6, atol: float = 1e-9):
    """Differences between two summaries: a list of ``(key, before, after)`` (timing keys left out).

    Numbers compare within ``rtol``/``atol``; anything else must be equal; a key present on one
    side only is a difference.
    """
    diffs = []
    for k in sorted(set(before) | set(after)):
        if is_timing_key(k):
            continue
        if k not in before or k not in after:
            diffs.append((k, before.get(k, "<absent>"), after.get(k, "<absent>")))
            continue
        x, y = before[k], after[k]
        num = (int, float)
        if isinstance(x, num) and isinstance(y, num) and not isinstance(x, bool):
            if not math.isclose(x, y, rel_tol=rtol, abs_tol=atol):
                diffs.append((k, x, y))
        elif x != y:
            diffs.append((k, x, y))
    return diffs


def compare_runs(before_root: Path, after_root: Path, rtol: float = 1e-6, atol: float = 1e-9):
    """Compare every study's ``summary.json`` in two result folders: ``{study: diffs}``."""
    out = {}
    before_root, after_root = Path(before_root), Path(after_root)
    names = sorted(
        {p.parent.name for p in before_root.glob("*/summary.json")}
        | {p.parent.name for p in after_root.glob("*/summary.json")}
    )
    for name in names:
        a, b = before_root / name / "summary.json", after_root / name / "summary.json"
        if not a.exists() or not b.exists():
            out[name] = [("<summary.json>", str(a.exists()), str(b.exists()))]
            continue
        out[name] = compare_summaries(
            json.loads(a.read_text()), json.loads(b.read_text()), rtol, atol
        )
    return out


# ----------------------------------------------------------------------------- report


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_report(out_root: Path) -> Path:
    """Gather ``results/<study>/`` into ``results/REPORT.md`` (summaries, notes, figures)."""
    out_root = Path(out_root)
    lines = ["# jaxkin results", "", f"Generated {time.strftime('%Y-%m-%d %H:%M:%S')}.", ""]
    order = list_studies()
    dirs = sorted(
        (d for d in out_root.iterdir() if d.is_dir() and (d / "summary.json").exists()),
        key=lambda d: (order.index(d.name) if d.name in order else len(order), d.name),
    )
    lines += ["## Contents", ""] + [f"- [{d.name}](#{d.name})" for d in dirs] + [""]
    for d in dirs:
        summary = json.loads((d / "summary.json").read_text())
        lines += [f"## {d.name}", ""]
        notes = d / "notes.md"
        if notes.exists():
            lines += [notes.read_text().rstrip(), ""]
        lines += ["| key | value |", "|---|---|"]
        lines += [f"| `{k}` | {_fmt(v)} |" for k, v in summary.items()]
        lines.append("")
        for png in sorted(d.glob("*.png")):
            lines += [f"![{png.stem}]({d.name}/{png.name})", ""]
        csvs = sorted(p.name for p in d.glob("*.csv"))
        if csvs:
            lines += ["Tables: " + ", ".join(f"[{c}]({d.name}/{c})" for c in csvs), ""]
    return write_text(out_root / "REPORT.md", "\n".join(lines) + "\n")

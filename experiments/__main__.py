"""``python -m experiments list | run NAME|FILE.toml|all [--smoke] [--out DIR] [--time-limit S] |
report [--out DIR] | compare BEFORE AFTER``.

``run`` with several studies prints, before each one, its expected time (from the last run in DIR,
else the config's ``expected_s``, measured on the project's 2-core machine), the time left for the
whole run, and at the end each study's time and the total. ``compare`` checks two result folders
study by study (every ``summary.json`` key but the timings, within ``--rtol``/``--atol``).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

from experiments import runner


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="list the studies")
    r = sub.add_parser("run", help="run a study (a name, a .toml config, or 'all')")
    r.add_argument("target", nargs="+")
    r.add_argument("--smoke", action="store_true", help="apply the config's [smoke] table")
    r.add_argument("--out", default="results", type=Path)
    r.add_argument(
        "--keep-going", action="store_true", help="with several targets, go on after a failure"
    )
    r.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="S",
        help="end the run (stacks printed, exit 1) if one study takes more than S seconds; "
        "also ends a hang inside native code",
    )
    p = sub.add_parser("report", help="gather results into DIR/REPORT.md")
    p.add_argument("--out", default="results", type=Path)
    c = sub.add_parser("compare", help="compare the summaries of two result folders")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    c.add_argument("--rtol", type=float, default=1e-6)
    c.add_argument("--atol", type=float, default=1e-9)
    args = ap.parse_args(argv)

    if args.cmd == "compare":
        return _compare(args)

    if args.cmd == "list":
        for name in runner.list_studies():
            print(name)
        return 0
    if args.cmd == "report":
        print(runner.write_report(args.out))
        return 0
    targets = []
    for t in args.target:
        if t == "all":
            targets += [s for s in runner.list_studies() if s != "benchmarks"]
        else:
            targets.append(t)
    if "benchmarks" not in targets:  # the benchmarks measure compile times: no cache there
        folder = runner.enable_compile_cache()
        if folder is not None:
            print(
                f"[experiments] JAX compile cache: {folder} (JAXKIN_JAX_CACHE=off disables it)",
                file=sys.stderr,
                flush=True,
            )
    return _run_all(targets, args)


def _run_all(targets, args) -> int:
    failed, times = [], {}
    expected = [runner.expected_seconds(t, args.out, args.smoke) for t in targets]
    t_start = time.perf_counter()
    for i, t in enumerate(targets):
        if len(targets) > 1:
            est, src = expected[i]
            left = [e for e, _ in expected[i:] if e is not None]
            n_unknown = sum(e is None for e, _ in expected[i:])
            msg = f"[{i + 1}/{len(targets)} {t}] expected {runner.fmt_duration(est)}"
            msg += f" ({src})" if src else ""
            msg += f"; about {runner.fmt_duration(sum(left))} left for the run"
            msg += f" (+{n_unknown} without an estimate)" if n_unknown else ""
            print(msg, file=sys.stderr, flush=True)
        note = None if args.smoke else runner.long_note(t)
        if note:
            print(f"[{t}] note: this study takes long: {note}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            runner.run_study(t, args.out, smoke=args.smoke, time_limit_s=args.time_limit)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            failed.append(t)
            if len(targets) == 1:
                return 2
        except Exception:
            traceback.print_exc()
            failed.append(t)
        times[t] = time.perf_counter() - t0
        if failed and not (args.keep_going or len(targets) > 1):
            return 1
    if len(targets) > 1:
        print("\nstudy times:", file=sys.stderr)
        for t, s in times.items():
            print(f"  {t:28s} {runner.fmt_duration(s):>9s}", file=sys.stderr)
        total = time.perf_counter() - t_start
        print(f"  {'total':28s} {runner.fmt_duration(total):>9s}", file=sys.stderr, flush=True)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _compare(args) -> int:
    res = runner.compare_runs(args.before, args.after, args.rtol, args.atol)
    bad = 0
    for name, diffs in res.items():
        print(f"{name}: {'same' if not diffs else f'{len(diffs)} differ'}")
        for k, a, b in diffs:
            print(f"    {k}: {a!r} -> {b!r}")
        bad += bool(diffs)
    print(f"{len(res)} studies compared, {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

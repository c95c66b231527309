"""``python -m experiments list | run NAME|FILE.toml|all [--smoke] [--out DIR] | report [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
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
    p = sub.add_parser("report", help="gather results into DIR/REPORT.md")
    p.add_argument("--out", default="results", type=Path)
    args = ap.parse_args(argv)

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
    failed = []
    for t in targets:
        try:
            runner.run_study(t, args.out, smoke=args.smoke)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            failed.append(t)
            if len(targets) == 1:
                return 2
        except Exception:
            traceback.print_exc()
            failed.append(t)
        if failed and not (args.keep_going or len(targets) > 1):
            return 1
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

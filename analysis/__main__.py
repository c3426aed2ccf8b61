"""Command line: `python -m analysis report RESULTS_DIR --out REPORT_DIR [--paper]`."""

from __future__ import annotations

import argparse
import sys
import time

from analysis.loading import AnalysisError
from analysis.report import report


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, write the report, print where it is; 2 on a user error."""
    parser = argparse.ArgumentParser(prog="python -m analysis",
                                     description="Reports from desim result files.")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("report", help="write report.md, report.html, figures and CSV tables")
    rep.add_argument("results_dir", metavar="RESULTS_DIR",
                     help="experiment directory (runs/<run_id>/... + summary.parquet) or a "
                          "directory of run directories")
    rep.add_argument("--out", required=True, metavar="REPORT_DIR", help="output directory")
    rep.add_argument("--reference", default=None,
                     help="controller compared against the others (default: rhgn when present)")
    rep.add_argument("--seed", type=int, default=0, help="bootstrap seed for study intervals")
    rep.add_argument("--workers", type=int, default=1,
                     help="processes reading traces (default 1)")
    rep.add_argument("--paper", action="store_true",
                     help="add the section 'Beside the paper': the paper's published tables "
                          "(analysis/paper.json) beside desim's values")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        result = report(args.results_dir, args.out, args.reference, seed=args.seed,
                        workers=args.workers, paper=args.paper)
    except AnalysisError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"wrote {result.markdown} and {result.html}: {len(result.figures)} figures, "
          f"{len(result.tables)} tables, {len(result.failed)} failed runs listed "
          f"({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

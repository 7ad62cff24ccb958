"""python -m uam_torchrl.report <multirun dir> [<more dirs> ...] [--out <dir>] [--compact] [--bound <oracle.json>]"""

from __future__ import annotations

import argparse
import sys

from uam_torchrl.report import ReportError, build_report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m uam_torchrl.report",
        description="Tables, figures and an offline dashboard from a sweep's run "
        "directories (reads files only: no training, no network).",
    )
    parser.add_argument("sources", nargs="+", help="multirun directories (searched recursively for runs)")
    parser.add_argument(
        "--out",
        default=None,
        help="where to write results.md, figures/ and index.html (default: <first source>/report)",
    )
    parser.add_argument(
        "--compact",
        action="store_true",
        help="results.md, index.html and PNG figures only: no page per run and no PDFs (what docs/paper holds)",
    )
    parser.add_argument(
        "--bound",
        default=None,
        help="an oracle.json (python -m uam_torchrl.oracle) for the runs' evaluation episodes: adds each "
        "setting's share of the perfect-information bound to the tables and claims, with rliable's figures",
    )
    args = parser.parse_args(argv)
    try:
        report = build_report(args.sources, args.out, compact=args.compact, bound=args.bound)
    except ReportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for bad in report.failed:
        print(f"failed run: {bad.name}: {bad.reason}", file=sys.stderr)
    print(
        f"{len(report.runs)} runs ({len(report.failed)} failed) -> {report.results_md}, {report.index_html}, "
        f"{len(report.figures)} figures in {report.out_dir / 'figures'}"
    )
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())

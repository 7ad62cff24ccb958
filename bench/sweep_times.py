"""Training time per run of a sweep, from each run's train_log.csv (collect_s + update_s per iteration):

    python bench/sweep_times.py multirun/paper-<date> [--out bench/results/sweep_times]

Prints a table by (algorithm, observability) and writes <out>.{json,md}. The times are as the sweep
ran them (make paper: two jobs side by side, one thread each), not measured alone; a seed trained
together with others (seeds=[...]) counts its share of the stack's time.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

from uam_torchrl.report.runs import discover
from uam_torchrl.rundir import TRAIN_LOG

RESULTS = Path(__file__).parent / "results"


def training_seconds(run_dir: Path) -> tuple[float, int, int]:
    """Seconds collecting + updating, iterations, and gradient updates of one run. A seed trained
    together with others logs the whole stack's time: its share is that over ``seeds_together``."""
    with open(run_dir / TRAIN_LOG) as f:
        rows = list(csv.DictReader(f))
    seconds = sum((float(r["collect_s"]) + float(r["update_s"])) / float(r.get("seeds_together") or 1) for r in rows)
    updates = int(float(rows[-1]["updates"])) if rows and rows[-1].get("updates") else 0
    return seconds, len(rows), updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweeps", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=RESULTS / "sweep_times")
    args = parser.parse_args()
    by_setting: dict[tuple[str, str], list[tuple[float, int, int]]] = {}
    for sweep in args.sweeps:
        runs, _ = discover(sweep)
        for run in runs:
            if (run.path / TRAIN_LOG).is_file():
                by_setting.setdefault((run.label, run.obs), []).append(training_seconds(run.path))
    lines = [
        "| algorithm | obs | runs | training time per run, mean (min–max) | iterations | gradient updates |",
        "|---|---|---|---|---|---|",
    ]
    summary = []
    for (label, obs), items in sorted(by_setting.items()):
        seconds = [s for s, _, _ in items]
        lines.append(
            f"| {label} | {obs.upper()} | {len(items)} | {statistics.fmean(seconds) / 60:.1f} min "
            f"({min(seconds) / 60:.1f}–{max(seconds) / 60:.1f}) | {items[0][1]} | {items[0][2]} |"
        )
        summary.append(
            {"label": label, "obs": obs, "seconds": seconds, "iterations": items[0][1], "updates": items[0][2]}
        )
    total = sum(s for items in by_setting.values() for s, _, _ in items)
    text = "\n".join(
        [
            f"Training time per run (`python bench/sweep_times.py {' '.join(map(str, args.sweeps))}`), "
            "as the sweep ran them:",
            "",
            *lines,
            "",
            f"All runs together: {total / 60:.0f} job-minutes of training.",
            "",
        ]
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".json").write_text(
        json.dumps({"sources": [str(s) for s in args.sweeps], "settings": summary, "total_seconds": total}, indent=2)
    )
    args.out.with_suffix(".md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

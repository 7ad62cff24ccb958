"""Learning at scale, summarised: the `+experiment=scale` sweep against issue #10's target.

    python run.py -m +experiment=scale hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1 \
        hydra.sweep.dir=multirun/scale-individual
    python docs/experiments/scripts/scale_learning.py multirun/scale-individual \
        --out docs/experiments/results/scale_learning_individual.json

For each seed of each algorithm: evaluation services per episode (deterministic actions, the
project's default; the learner also with sampled actions, evaluated here once and kept under its
run's evaluations/), aircraft lost, training minutes, and the learner's services as a multiple of
Monte Carlo's mean on the same map. Target: >= 5x Monte Carlo in each of >= 3 seeds of each
learner, within 30 minutes of training on 2 cores. Writes
docs/experiments/results/scale_learning.{json,md} (or --out); the sweep's default directory is
multirun/scale-main, the first sweep (team reward).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from uam_torchrl.cli import untrained_presets
from uam_torchrl.rundir import CHECKPOINTS, EVALUATIONS, METRICS, TRAIN_LOG, is_finished, iteration_file

RESULTS = Path(__file__).resolve().parents[1] / "results"
TARGET_MULTIPLE, TARGET_MINUTES = 5.0, 30.0
BASELINES = untrained_presets()  # monte_carlo and greedy


def _train_log(run_dir: Path) -> list[dict]:
    from uam_torchrl.loggers import CSVLog

    return CSVLog(run_dir / TRAIN_LOG).read()


def _training_minutes(log: list[dict]) -> float:
    return sum(float(r["collect_s"]) + float(r["update_s"]) for r in log) / 60


def _evaluation(checkpoint: Path, overrides: dict, out: Path) -> dict:
    """The metrics of ``checkpoint`` evaluated into ``out``: read back when that was done before."""
    from uam_torchrl.evaluate import evaluate_checkpoint

    if is_finished(out):
        return json.loads((out / METRICS).read_text())
    return evaluate_checkpoint(checkpoint, overrides, out)[0]


def _sampled(run_dir: Path, episodes: int) -> dict:
    return _evaluation(
        run_dir,
        {"eval": {"exploration": "random", "episodes": episodes, "num_envs": episodes, "video": False}},
        run_dir / EVALUATIONS / f"sampled_episodes{episodes}",
    )


def _best_window(run_dir: Path, window: int, log: list[dict], own: dict) -> dict | None:
    """The checkpoint after the ``window`` iterations of ``log`` with the most services (a choice the
    training log alone makes, no evaluation episode involved; what `train.keep_best=<window>` picks),
    evaluated like the last one. ``own``: the run's metrics.json, read when keep_best evaluated it."""
    from uam_torchrl.checkpoint import best_window_iteration

    services = [float(r["services"]) for r in log]
    best = best_window_iteration(services, window, run_dir / CHECKPOINTS)
    if best is None:
        return None
    own_choice = (own.get("keep_best"), own.get("keep_best_by", "training"), own.get("evaluated_iteration"))
    if own_choice == (window, "training", best):
        metrics = own  # train.keep_best=<window> already evaluated this checkpoint, on the same episodes
    else:
        metrics = _evaluation(
            iteration_file(run_dir / CHECKPOINTS, best),
            {"eval": {"video": False}},
            run_dir / EVALUATIONS / f"best_window{window}_iter{best}",
        )
    return {"iteration": best, "services": metrics["services_per_episode"], "minutes": _training_minutes(log)}


def _validated(run_dir: Path, window: int, seed: int, log: list[dict], own: dict) -> dict | None:
    """The checkpoint among those at ``window``, 2·``window``, … whose policy serves most on the
    validation episodes of ``seed`` (what `train.keep_best=<window> train.keep_best_by=validation
    train.validation_seed=<seed>` picks, by the same function), evaluated like the last one."""
    from uam_torchrl.policy import load_policy
    from uam_torchrl.train import keep_best

    selection = {"keep_best": window, "keep_best_by": "validation", "validation_seed": seed}
    if all(own.get(key) == value for key, value in selection.items()):  # the run chose so itself
        chosen, metrics = own, own
    else:
        # checkpoint_every: the run is not trained again, and its checkpoints are what they are
        loaded = load_policy(run_dir, overrides={"train": {**selection, "checkpoint_every": window}})
        chosen = keep_best(loaded.run, loaded.algo, run_dir, len(log))
        if not chosen["validation_services"]:  # no checkpoint ends a window
            return None
        metrics = _evaluation(
            iteration_file(run_dir / CHECKPOINTS, chosen["evaluated_iteration"]),
            {"eval": {"video": False}},
            run_dir / EVALUATIONS / f"validated{window}_seed{seed}_iter{chosen['evaluated_iteration']}",
        )
    return {
        "iteration": chosen["evaluated_iteration"],
        "services": metrics["services_per_episode"],
        "minutes": _training_minutes(log),
        "validation_services": chosen["validation_services"],
    }


def _meets_target(result: dict | None) -> bool:
    return bool(result) and result.get("x_monte_carlo", 0) >= TARGET_MULTIPLE and result["minutes"] <= TARGET_MINUTES


def _checkpoint_suffixes(best_window: int | None, validation_seed: int | None = None) -> tuple[str, ...]:
    """The evaluated checkpoints a report counts: the run's own, with --best-window the best window's,
    and with --validation-seed too the best on validation episodes."""
    if not best_window:
        return ("",)
    return ("", "_best_window", "_validated") if validation_seed is not None else ("", "_best_window")


def _target_counts(rows: list[dict], best_window: int | None, validation_seed: int | None = None) -> dict:
    """How many of one learner's seeds meet the target, with its own checkpoint, its best-window one
    and its best-on-validation one (a seed run twice counts once)."""
    counts = {"seeds": len({r["seed"] for r in rows})}
    for suffix in _checkpoint_suffixes(best_window, validation_seed):
        met = {r["seed"] for r in rows if _meets_target(r.get(suffix[1:]) if suffix else r)}
        counts.update({f"seeds_meeting_target{suffix}": len(met), f"target_met{suffix}": len(met) >= 3})
    return counts


def summarize(
    sweep: Path,
    best_window: int | None = None,
    baselines: Path | None = None,
    iterations: int | None = None,
    validation_seed: int | None = None,
) -> dict:
    """``baselines``: a sweep on the same map whose Monte Carlo and greedy runs stand in for the
    sweep's own (for learner runs trained alone, outside the preset's sweep). ``iterations``: read
    longer runs as if they had stopped there (training minutes and best windows from their first
    ``iterations``; a run's first iterations do not depend on its budget)."""
    runs = []
    metrics_files = sorted(sweep.glob(f"*/{METRICS}"))
    if baselines is not None:
        metrics_files += [
            f for f in sorted(baselines.glob(f"*/{METRICS}")) if json.loads(f.read_text())["algo"] in BASELINES
        ]
    for metrics_file in metrics_files:
        metrics = json.loads(metrics_file.read_text())
        run_dir = metrics_file.parent
        log = _train_log(run_dir)
        row = {
            "run": run_dir.name,
            "algo": metrics["algo"],
            "seed": metrics["seed"],
            "services": metrics["services_per_episode"],
            "aircraft_lost": metrics["aircraft_lost_per_episode"],
            "arrived": metrics["passengers_arrived_per_episode"],
            "minutes": _training_minutes(log),
        }
        if metrics["algo"] not in BASELINES:
            row["services_sampled"] = _sampled(run_dir, metrics["episodes"])["services_per_episode"]
            if best_window:
                row["best_window"] = _best_window(run_dir, best_window, log[:iterations], metrics)
            if best_window and validation_seed is not None:
                row["validated"] = _validated(run_dir, best_window, validation_seed, log, metrics)
        runs.append(row)
    if not runs:
        raise SystemExit(f"no finished runs (metrics.json) under {sweep}")
    by_algo: dict[str, list[dict]] = {}
    for row in runs:
        by_algo.setdefault(row["algo"], []).append(row)
    baseline = (
        statistics.mean(r["services"] for r in by_algo.get("monte_carlo", [])) if "monte_carlo" in by_algo else None
    )
    greedy = statistics.mean(r["services"] for r in by_algo["greedy"]) if "greedy" in by_algo else None
    for row in runs:
        if baseline:
            row["x_monte_carlo"] = row["services"] / baseline
            if "services_sampled" in row:
                row["x_monte_carlo_sampled"] = row["services_sampled"] / baseline
            for chosen in ("best_window", "validated"):
                if row.get(chosen):
                    row[chosen]["x_monte_carlo"] = row[chosen]["services"] / baseline
    report = {
        "sweep": str(sweep),
        "runs": runs,
        "monte_carlo_mean": baseline,
        "greedy_mean": greedy,
        "target": f">= {TARGET_MULTIPLE:g}x Monte Carlo (deterministic evaluation) within "
        f"{TARGET_MINUTES:g} min of training, in >= 3 seeds of each learner",
        "iterations": iterations,
        "learners": {
            algo: _target_counts(rows, best_window, validation_seed)
            for algo, rows in by_algo.items()
            if algo not in BASELINES
        },
    }
    # Each learner is held to the target on its own seeds: two learners with 2 seeds each are not 4.
    for suffix in _checkpoint_suffixes(best_window, validation_seed):
        report[f"target_met{suffix}"] = bool(report["learners"]) and all(
            counts[f"target_met{suffix}"] for counts in report["learners"].values()
        )
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", nargs="?", type=Path, default=Path("multirun/scale-main"))
    parser.add_argument("--out", type=Path, default=RESULTS / "scale_learning.json")
    parser.add_argument(
        "--best-window",
        type=int,
        default=None,
        metavar="K",
        help="also evaluate each learner's checkpoint that ends its best K-iteration training window",
    )
    parser.add_argument(
        "--baselines",
        type=Path,
        default=None,
        metavar="SWEEP",
        help="take Monte Carlo and greedy from this sweep on the same map (for learners run alone)",
    )
    parser.add_argument(
        "--iterations",
        type=int,
        default=None,
        metavar="N",
        help="with --best-window: choose among the windows of the first N iterations and count "
        "their training minutes, as if the runs had stopped there",
    )
    parser.add_argument(
        "--validation-seed",
        type=int,
        default=None,
        metavar="S",
        help="with --best-window K: also evaluate the checkpoint (at K, 2K, ...) that serves most on the "
        "validation episodes of seed S (train.keep_best_by=validation)",
    )
    args = parser.parse_args(argv)
    if args.iterations is not None and (args.iterations < 1 or not args.best_window):
        parser.error(f"--iterations {args.iterations}: expected an integer >= 1, with --best-window")
    if args.validation_seed is not None and (args.validation_seed < 0 or not args.best_window or args.iterations):
        parser.error(
            f"--validation-seed {args.validation_seed}: expected an integer >= 0, with --best-window and "
            "without --iterations"
        )
    if args.baselines is not None and not args.baselines.is_dir():
        parser.error(f"--baselines {args.baselines}: no such directory")
    report = summarize(args.sweep, args.best_window, args.baselines, args.iterations, args.validation_seed)
    lines = [
        "| algorithm | seed | services per episode | sampled actions | × Monte Carlo | aircraft lost | training min |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["runs"]:
        sampled = f"{r['services_sampled']:.1f}" if "services_sampled" in r else "–"
        multiple = f"{r['x_monte_carlo']:.2f}" if "x_monte_carlo" in r else "–"
        lines.append(
            f"| {r['algo']} | {r['seed']} | {r['services']:.2f} | {sampled} | {multiple} | "
            f"{r['aircraft_lost']:.2f} | {r['minutes']:.1f} |"
        )
    titles = {
        "best_window": f"Best {args.best_window}-iteration training window's checkpoint",
        "validated": f"Checkpoint that serves most on validation seed {args.validation_seed}",
    }
    for choice, title in titles.items():
        chosen = [r for r in report["runs"] if r.get(choice)]
        if not chosen:
            continue
        lines += [
            "",
            f"{title}, deterministic evaluation:",
            "",
            "| algorithm | seed | iteration | services per episode | × Monte Carlo | training min |",
            "|---|---|---|---|---|---|",
        ]
        for r in chosen:
            best = r[choice]
            multiple = f"{best['x_monte_carlo']:.2f}" if "x_monte_carlo" in best else "–"
            lines.append(
                f"| {r['algo']} | {r['seed']} | {best['iteration']} | {best['services']:.2f} | {multiple} | "
                f"{best['minutes']:.1f} |"
            )

    def shown(value):
        return "–" if value is None else f"{value:.2f}"

    lines += [
        "",
        f"Monte Carlo mean {shown(report['monte_carlo_mean'])}, greedy mean {shown(report['greedy_mean'])} "
        f"services per episode; target {report['target']}:",
    ]
    scope = f" within the first {args.iterations} iterations" if args.iterations else ""
    for algo, counts in report["learners"].items():
        line = (
            f"- {algo}: {counts['seeds_meeting_target']} of {counts['seeds']} seeds, "
            f"{'met' if counts['target_met'] else 'not met'}"
        )
        if "target_met_best_window" in counts:
            line += (
                f"; with the best {args.best_window}-iteration window{scope}: "
                f"{counts['seeds_meeting_target_best_window']} of {counts['seeds']} seeds, "
                f"{'met' if counts['target_met_best_window'] else 'not met'}"
            )
        if "target_met_validated" in counts:
            line += (
                f"; with the best on validation seed {args.validation_seed}: "
                f"{counts['seeds_meeting_target_validated']} of {counts['seeds']} seeds, "
                f"{'met' if counts['target_met_validated'] else 'not met'}"
            )
        lines.append(line + ".")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

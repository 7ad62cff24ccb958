"""How much of the gap to the greedy dispatcher is the evaluation's choice of action: every trained
run of a sweep evaluated again on the same 100 episodes with sampled actions (as in training)
instead of each policy's most likely valid action (the paper's inference, run.py's default):

    python docs/experiments/scripts/eval_exploration.py multirun/paper-<date>/paper [--threads 1]

Writes each run's sampled evaluation under <run dir>/evaluations/ (kept, never overwritten: a
second call reads it back) and the comparison to docs/experiments/results/eval_exploration.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from uam_torchrl.checkpoint import load_checkpoint
from uam_torchrl.config import to_run_config
from uam_torchrl.evaluate import evaluate_checkpoint, evaluation_dir
from uam_torchrl.report.runs import discover
from uam_torchrl.report.stats import iqm_interval
from uam_torchrl.rundir import METRICS, is_finished

RESULTS = Path(__file__).resolve().parents[1] / "results"
RANDOM = {"eval": {"exploration": "random"}}


def sampled_metrics(run_dir: Path) -> dict:
    state = load_checkpoint(run_dir)
    config = state["config"]
    config["eval"] = {**config["eval"], **RANDOM["eval"]}
    target = evaluation_dir(run_dir, state, to_run_config(config))
    if is_finished(target):
        return json.loads((target / METRICS).read_text())
    return evaluate_checkpoint(run_dir, RANDOM)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweeps", nargs="+", type=Path)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    rows: dict[tuple[str, str], list[dict]] = {}
    greedy: dict[str, list[float]] = {}
    for sweep in args.sweeps:
        runs, _ = discover(sweep)
        for run in runs:
            if run.algo == "greedy":
                greedy.setdefault(run.obs, []).append(run.metrics["services_per_episode"])
            if not run.trains:
                continue
            sampled = sampled_metrics(run.path)
            rows.setdefault((run.label, run.obs), []).append(
                {
                    "seed": run.seed,
                    "deterministic": run.metrics["services_per_episode"],
                    "random": sampled["services_per_episode"],
                    "lost_deterministic": run.metrics["aircraft_lost_per_episode"],
                    "lost_random": sampled["aircraft_lost_per_episode"],
                }
            )
    greedy_iqm = {obs: iqm_interval(values).estimate for obs, values in greedy.items()}
    report = {
        "benchmark": "eval_exploration",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "sources": [str(s) for s in args.sweeps],
        "greedy_services_iqm": greedy_iqm,
        "settings": [],
    }
    lines = [
        "| algorithm | obs | seeds | services, most likely action (IQM [95 % CI]) | services, sampled action | "
        "share of greedy: most likely / sampled | per seed (most likely → sampled) |",
        "|---|---|---|---|---|---|---|",
    ]
    for (label, obs), seeds in sorted(rows.items()):
        seeds.sort(key=lambda r: r["seed"])
        det = iqm_interval([r["deterministic"] for r in seeds])
        rnd = iqm_interval([r["random"] for r in seeds])
        base = greedy_iqm.get(obs) or greedy_iqm.get("pomdp")
        share = f"{det.estimate / base:.0%} / {rnd.estimate / base:.0%}" if base else "–"
        per_seed = ", ".join(f"{r['deterministic']:.1f} → {r['random']:.1f}" for r in seeds)
        lines.append(
            f"| {label} | {obs.upper()} | {len(seeds)} | {det.format()} | {rnd.format()} | {share} | {per_seed} |"
        )
        report["settings"].append(
            {"label": label, "obs": obs, "seeds": seeds, "deterministic_iqm": det.estimate, "random_iqm": rnd.estimate}
        )
    note = (
        "Greedy dispatcher (IQM over its seeds): "
        + ", ".join(f"{obs.upper()} {v:.2f}" for obs, v in sorted(greedy_iqm.items()))
        + "."
    )
    text = "\n".join(
        [
            f"Sampled vs most likely action in evaluation (`python docs/experiments/scripts/eval_exploration.py "
            f"{' '.join(map(str, args.sweeps))}`), 100 evaluation episodes (eval.seed 2023).",
            "",
            *lines,
            "",
            note,
            "",
        ]
    )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "eval_exploration.json").write_text(json.dumps(report, indent=2))
    (RESULTS / "eval_exploration.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

"""Learning from greedy_local at 100 aircraft (issue #28's scale target: imitation, or a rule prior,
then PPO), summarised run by run.

    python docs/experiments/scripts/scale_imitation.py multirun/scale_imitation/2026-12-18-levers \
        multirun/scale_imitation/2026-12-18-imitation --out docs/experiments/results/scale_imitation

For every run directory under the given ones (each with a config.yaml): the last imitation round's
agreement with the rule, the imitated policy's evaluation services (imitation/metrics.json), the
training services (sampled actions) by windows of 10 RL iterations, the evaluation after RL when
the run finished, and the minutes of RL training (train_log.csv). The reference is greedy_local's
201.35 on the same 20 evaluation episodes (`algo=greedy_local` under `+experiment=scale`).
Writes <out>.json and <out>.md.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from uam_torchrl.rundir import CONFIG, IMITATION_DIR, IMITATION_LOG, METRICS, TRAIN_LOG

RULE_SERVICES = 201.35  # greedy_local, +experiment=scale, eval.seed 2023, 20 episodes (docs/results.md)
WINDOW = 10


def _rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def _services(path: Path) -> float | None:
    return json.loads(path.read_text())["services_per_episode"] if path.exists() else None


def _overrides(run_dir: Path) -> list[str]:
    """The run's command-line overrides (Hydra's .hydra/overrides.yaml), less the machinery ones."""
    from omegaconf import OmegaConf

    path = run_dir / ".hydra" / "overrides.yaml"
    if not path.exists():
        return []
    skip = ("threads=", "logger=", "hydra", "+experiment=", "algo.name=")  # algo.name: the CLI's run name
    return [o for o in OmegaConf.to_container(OmegaConf.load(path), resolve=False) if not o.startswith(skip)]


def summarise(run_dir: Path) -> dict:
    imitation = _rows(run_dir / IMITATION_LOG)
    train = _rows(run_dir / TRAIN_LOG)
    services = [float(r["services"]) for r in train]
    windows = [sum(services[k : k + WINDOW]) / len(services[k : k + WINDOW]) for k in range(0, len(services), WINDOW)]
    return {
        "run": str(run_dir),
        "overrides": _overrides(run_dir),
        "imitation_rounds": len(imitation),
        "agreement": float(imitation[-1]["agreement"]) if imitation else None,
        "imitated_services": _services(run_dir / IMITATION_DIR / METRICS),
        "rl_iterations": len(train),
        "training_services_by_window": [round(w, 1) for w in windows],
        "evaluated_services": _services(run_dir / METRICS) if train else None,
        "rl_minutes": round(sum(float(r["collect_s"]) + float(r["update_s"]) for r in train) / 60, 1),
    }


def _share(services: float | None) -> str:
    return "" if services is None else f"{services:.2f} ({services / RULE_SERVICES:.0%})"


def markdown(rows: list[dict]) -> str:
    lines = [
        f"Learning from greedy_local at 100 aircraft on dfw_metro (reference: greedy_local's {RULE_SERVICES}):",
        "",
        "| run | overrides | rounds | agreement | after imitation alone | RL iterations | training services per "
        f"{WINDOW} RL iterations | after RL | RL min |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        windows = " → ".join(f"{w:.0f}" for w in row["training_services_by_window"])
        agreement = "" if row["agreement"] is None else f"{row['agreement']:.3f}"
        lines.append(
            f"| {Path(row['run']).name} | {' '.join(row['overrides'])} | {row['imitation_rounds']} | {agreement} | "
            f"{_share(row['imitated_services'])} | {row['rl_iterations']} | {windows} | "
            f"{_share(row['evaluated_services'])} | {row['rl_minutes']} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results" / "scale_imitation")
    args = parser.parse_args()
    runs = sorted({c.parent for d in args.dirs for c in d.rglob(CONFIG) if c.parent.name != ".hydra"})
    rows = [summarise(run) for run in runs]
    args.out.with_suffix(".json").write_text(json.dumps(rows, indent=2) + "\n")
    text = markdown(rows)
    args.out.with_suffix(".md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

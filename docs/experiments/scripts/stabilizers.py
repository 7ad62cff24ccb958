"""Which stabilisers make the paper's TD actor-critic learn: a ladder, one lever added per rung.

    python docs/experiments/scripts/stabilizers.py [--seeds 0 1 2] [--preset-seeds 0 1 2 3 4] [--rungs 0 1 2]
                                                   [--variants NAME ...] [--jobs 2] [--out multirun/stabilizers]

Each rung is `python run.py algo=commnet_ctde_literal obs=pomdp seed=<k>` plus the overrides of
every rung up to it (rung 0 is the literal reading of the paper: its reward, Algorithm 1's replay
schedule, Table IV's rates); the last rung is the `commnet_ctde` preset (checked), run over
``--preset-seeds``. Each variant changes one thing of the preset (a stabiliser left out, or one
more added). Runs go to
``--out/<rung>_seed<k>/`` (two side by side, one torch thread each); a finished run is read, not
rerun. The table of services per seed goes to docs/experiments/results/stabilizers.{json,md}; Monte
Carlo on the same evaluation episodes is the yardstick (the issue's target: 5× it in every seed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from uam_torchrl.rundir import METRICS

ROOT = Path(__file__).resolve().parents[3]
RESULTS = ROOT / "docs" / "experiments" / "results"

# (name, what the lever is, its overrides); rung k runs with the overrides of rungs 0..k.
RUNGS: list[tuple[str, str, list[str]]] = [
    ("literal", "the paper read literally (algo=commnet_ctde_literal)", []),
    (
        "potential",
        "reward shaping: the energy and seat-distance terms paid as a potential difference",
        ["env.reward.shaping=potential"],
    ),
    (
        "importance",
        "truncated importance weights min(1, π/μ) on the replayed actor step",
        ["trainer.importance_weight_clip=1.0"],
    ),
    (
        "actor_lr",
        "actor learning rate 1e-4 instead of Table IV's 1e-2 (= the commnet_ctde preset)",
        ["trainer.lr_actor=0.0001"],
    ),
]
# One change to the preset each: leave one stabiliser out, or add one more.
VARIANTS: list[tuple[str, str, list[str]]] = [
    ("without_potential", "the preset with the paper's per-step reward", ["env.reward.shaping=paper"]),
    ("without_importance", "the preset without importance weights", ["trainer.importance_weight_clip=null"]),
    ("plus_individual", "the preset, each actor's δ from its own reward", ["trainer.reward=individual"]),
    ("plus_entropy", "the preset with an entropy bonus of 0.01", ["trainer.entropy_coeff=0.01"]),
]
BASELINE = "monte_carlo"
REFERENCE = "greedy"  # the rule-based dispatcher: how far from a good dispatcher (issue's goal: 50 %)
PRESET = "commnet_ctde"


def overrides_for(rung: int) -> list[str]:
    return [o for _, _, overrides in RUNGS[: rung + 1] for o in overrides]


def check_last_rung_is_the_preset() -> None:
    """The ladder ends on the shipped preset: compose both and compare (the label aside)."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from uam_torchrl.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        ladder = compose("config", overrides=["algo=commnet_ctde_literal", *overrides_for(len(RUNGS) - 1)])
        preset = compose("config", overrides=[f"algo={PRESET}"])
    ladder, preset = OmegaConf.to_container(ladder, resolve=True), OmegaConf.to_container(preset, resolve=True)
    ladder.pop("label", None), preset.pop("label", None)
    if ladder != preset:
        raise SystemExit(f"stabilizers.py: the last rung is not algo={PRESET}; update RUNGS or the preset")


def run_one(out: Path, name: str, args: list[str]) -> dict:
    run_dir = out / name
    metrics = run_dir / METRICS
    if not metrics.exists():
        command = [sys.executable, "run.py", *args, "obs=pomdp", "threads=1", "logger=csv", f"hydra.run.dir={run_dir}"]
        log = out / f"{name}.log"
        with log.open("w") as f:
            done = subprocess.run(command, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed (exit {done.returncode}); see {log}")
    return json.loads(metrics.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds of rungs and variants")
    parser.add_argument("--preset-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument(
        "--rungs",
        type=int,
        nargs="*",
        default=list(range(len(RUNGS) - 1)),
        help="ladder rungs to run besides the preset (the last rung)",
    )
    parser.add_argument("--variants", nargs="*", default=[name for name, _, _ in VARIANTS])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "multirun" / "stabilizers")
    args = parser.parse_args()
    check_last_rung_is_the_preset()
    args.out.mkdir(parents=True, exist_ok=True)
    all_seeds = sorted(set(args.seeds) | set(args.preset_seeds))
    # The preset and its yardstick first: they carry the claim.
    jobs = {(PRESET, seed): [f"algo={PRESET}", f"seed={seed}"] for seed in args.preset_seeds}
    jobs.update({(BASELINE, seed): [f"algo={BASELINE}", f"seed={seed}"] for seed in all_seeds})
    jobs[(REFERENCE, 0)] = [f"algo={REFERENCE}", "seed=0"]  # deterministic: one seed is all seeds
    # Then what each stabiliser does alone (leave one out), the ladder, and the extra levers.
    variants = {name: (lever, overrides) for name, lever, overrides in VARIANTS if name in args.variants}
    ordered = (
        [v for v in variants if v.startswith("without_")]
        + [("rung", r) for r in args.rungs]
        + [v for v in variants if not v.startswith("without_")]
    )
    for item in ordered:
        for seed in args.seeds:
            if isinstance(item, tuple):
                rung = item[1]
                jobs[(RUNGS[rung][0], seed)] = ["algo=commnet_ctde_literal", f"seed={seed}", *overrides_for(rung)]
            else:
                jobs[(item, seed)] = [f"algo={PRESET}", f"seed={seed}", *variants[item][1]]
    with ThreadPoolExecutor(args.jobs) as pool:
        futures = {key: pool.submit(run_one, args.out, f"{key[0]}_seed{key[1]}", argv) for key, argv in jobs.items()}
        metrics = {key: future.result() for key, future in futures.items()}

    baseline = {seed: metrics[(BASELINE, seed)]["services_per_episode"] for seed in all_seeds}
    table = [(rung, RUNGS[rung][0], RUNGS[rung][1], overrides_for(rung), args.seeds) for rung in args.rungs]
    table.append((len(RUNGS) - 1, PRESET, RUNGS[-1][1], [f"algo={PRESET}"], args.preset_seeds))
    table += [
        ("–", name, lever, [f"algo={PRESET}", *overrides], args.seeds) for name, (lever, overrides) in variants.items()
    ]
    rows = []
    for rung, name, lever, overrides, seeds in table:
        per_seed = [metrics[(name, seed)] for seed in seeds]
        services = [m["services_per_episode"] for m in per_seed]
        rows.append(
            {
                "rung": rung,
                "name": name,
                "lever": lever,
                "overrides": overrides,
                "seeds": seeds,
                "services_per_seed": services,
                "times_monte_carlo": [s / max(baseline[seed], 1e-9) for s, seed in zip(services, seeds)],
                "aircraft_lost_per_seed": [m["aircraft_lost_per_episode"] for m in per_seed],
                "landings_incl_start": [m["landings_per_agent_incl_start"] for m in per_seed],
                "types_incl_start": [m["vertiport_types_per_agent_incl_start"] for m in per_seed],
                "min_soc": [m["min_soc"] for m in per_seed],
            }
        )
    greedy = metrics[(REFERENCE, 0)]["services_per_episode"]
    preset_mean = sum(rows[len(args.rungs)]["services_per_seed"]) / len(args.preset_seeds)
    lines = [
        "commnet_ctde, POMDP, the paper's budget (5 500 episodes), 100 evaluation episodes. Monte Carlo serves "
        + ", ".join(f"{baseline[s]:.2f} (seed {s})" for s in all_seeds)
        + " on the same evaluation episodes; "
        f"the greedy dispatcher {greedy:.2f}, and the preset's mean ({preset_mean:.2f}) is "
        f"{100 * preset_mean / greedy:.0f} % of it.",
        "",
        "| rung | setting | change | seeds | services / episode per seed | × Monte Carlo per seed "
        "| ≥ 5× in every seed | landings / agent (incl. start) | types / agent (incl. start) | lowest SoC "
        "| aircraft lost / episode |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        mean = lambda values: sum(values) / len(values)  # noqa: E731
        lines.append(
            f"| {row['rung']} | `{row['name']}` | {row['lever']} | {', '.join(map(str, row['seeds']))} "
            f"| {', '.join(f'{s:.2f}' for s in row['services_per_seed'])} "
            f"| {', '.join(f'{x:.1f}' for x in row['times_monte_carlo'])} "
            f"| {'yes' if min(row['times_monte_carlo']) >= 5 else 'no'} "
            f"| {mean(row['landings_incl_start']):.3f} | {mean(row['types_incl_start']):.3f} "
            f"| {mean(row['min_soc']):.2f} | {mean(row['aircraft_lost_per_seed']):.1f} |"
        )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "stabilizers.json").write_text(
        json.dumps(
            {"seeds": args.seeds, "monte_carlo_services": baseline, "greedy_services": greedy, "rows": rows}, indent=2
        )
        + "\n"
    )
    (RESULTS / "stabilizers.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

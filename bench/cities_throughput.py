"""What per-environment maps cost the step (issue #47 item 2): the default step of this checkout
against a baseline revision's, side by side, and a batch of cities against one map of the same size.

    python bench/cities_throughput.py [--baseline fdf4bd1] [--num-envs 1 64 1024] [--steps 120] [--rounds 3]

Each figure is agent-steps per second inside ``env.step_and_maybe_reset`` with random valid actions
(eager step, one thread), the best of ``--rounds`` runs after a warm-up. Every run is its own
process, and the settings take turns round by round (baseline, this checkout, cities, ...), so a
slow spell of a shared machine hits them all. The baseline is ``git archive`` of the revision into a
temporary folder, imported in its own process. Prints a table and writes
bench/results/cities_throughput.{json,md}. Target: the default step of this checkout within 10 %
of the baseline's.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "cities_throughput"
TARGET_RATIO = 0.9

# One measurement in a fresh process: the default env, or env=cities' settings (egocentric, a city
# per environment) beside the same observation on the one Dallas map.
MEASURE = r"""
import json, sys, time, torch
torch.set_num_threads(1)
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action
setting, num_envs, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
if setting == "default":
    config = EnvConfig()
else:
    from uam_torchrl.env.config import CitiesConfig, ObservationConfig
    seen = ObservationConfig(frame="egocentric", nearest_aircraft=4, nearest_vertiports=8)
    config = EnvConfig(observation=seen, cities=CitiesConfig(enabled=setting == "cities"))
env = UAMEnv(config, num_envs=num_envs, seed=0)
generator = torch.Generator().manual_seed(0)
td = env.reset()
def run(count):
    global td
    spent = 0.0
    for _ in range(count):
        td.set(env.action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
        start = time.perf_counter()
        _, td = env.step_and_maybe_reset(td)
        spent += time.perf_counter() - start
    return spent
run(20)
print(json.dumps({"agent_steps_per_s": steps * num_envs * env.num_agents / run(steps)}))
"""


def measure(python_path: Path, setting: str, num_envs: int, steps: int) -> float:
    out = subprocess.run(
        [sys.executable, "-c", MEASURE, setting, str(num_envs), str(steps)],
        capture_output=True,
        text=True,
        check=True,
        cwd=python_path,
        env={"PYTHONPATH": str(python_path), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"},
    )
    return json.loads(out.stdout.strip().splitlines()[-1])["agent_steps_per_s"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", default="fdf4bd1", help="the revision before per-environment maps")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 64, 1024])
    parser.add_argument("--steps", type=int, default=120)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "archive", args.baseline], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        settings = {
            "baseline default": (Path(tmp), "default"),
            "default": (ROOT, "default"),
            "egocentric, Dallas": (ROOT, "egocentric"),
            "egocentric, cities": (ROOT, "cities"),
        }
        best = {(name, n): 0.0 for name in settings for n in args.num_envs}
        for _ in range(args.rounds):
            for n in args.num_envs:
                for name, (path, setting) in settings.items():
                    best[name, n] = max(best[name, n], measure(path, setting, n, args.steps))
    rows = []
    for n in args.num_envs:
        base = best["baseline default", n]
        rows.append(
            {
                "num_envs": n,
                **{name: round(best[name, n]) for name in settings},
                "default / baseline": round(best["default", n] / base, 3),
                "cities / egocentric Dallas": round(best["egocentric, cities", n] / best["egocentric, Dallas", n], 3),
            }
        )
    met = all(row["default / baseline"] >= TARGET_RATIO for row in rows)
    report = {
        "baseline": args.baseline,
        "rows": rows,
        "target": f"default / baseline >= {TARGET_RATIO}",
        "met": met,
        "steps": args.steps,
        "rounds": args.rounds,
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
    }
    header = ["envs", *settings, "default / baseline", "cities / egocentric Dallas"]
    lines = [
        f"# Per-environment maps: the step's cost (agent-steps/s, eager, one thread; baseline {args.baseline})",
        "",
        f"`python bench/cities_throughput.py --baseline {args.baseline}`, best of {args.rounds} turns of "
        f"{args.steps} steps each. Target: default / baseline >= {TARGET_RATIO}: **{'met' if met else 'not met'}**.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for row in rows:
        values = [row["num_envs"], *(f"{row[name]:,}" for name in settings)]
        values += [row["default / baseline"], row["cities / egocentric Dallas"]]
        lines.append("| " + " | ".join(str(v) for v in values) + " |")
    text = "\n".join(lines) + "\n"
    print(text)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    args.output.with_suffix(".md").write_text(text)
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())

"""How the simulator scales with the fleet J and the network N: agent-steps/s and peak memory.

    python bench/scale.py [--agents 10 30 100 300 1000] [--vertiports 5 20 100] [--agent-slots 40960]
                          [--seconds 3] [--train-agents 10 100 1000] [--train-slots 2000]
                          [--threads 2] [--out bench/results/scale.json]

Each point runs in its own process (so its peak memory is its own): J aircraft on a map of N
vertiports (N = 5: the Dallas map; otherwise a generated city, seed 0), num_envs = agent-slots / J
(at least 1) so every point steps about as many aircraft at once, once with the paper's observation
and once with the k-nearest one (8 aircraft, 6 pads). The rate is the whole loop (random valid
actions + step_and_maybe_reset), best of 3 runs of about --seconds each; the memory is the peak
resident set minus the process's size before the environment was built. A log-log fit of time per
step against J and N gives the exponents; the peak memory's fit gives where 24 GiB runs out.
Then the training side: commnet_mappo's agent-frames/s at --train-agents on the 20-site city with
the k-nearest observation, num_envs = train-slots / J (at least 2). Writes bench/results/scale.json,
scale.md and scale.png.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from uam_torchrl.rundir import TRAIN_LOG

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
NEAREST = {"nearest_aircraft": 8, "nearest_vertiports": 6}
MACHINE_GIB = 24.0


def _rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _map_file(num_vertiports: int, directory: Path) -> str:
    if num_vertiports == 5:
        return "dallas"
    from uam_torchrl.env.maps import generate_city, write_map

    out = directory / f"city_n{num_vertiports}.yaml"
    if not out.exists():
        write_map(generate_city(num_vertiports, seed=0), out, command=f"bench/scale.py (N={num_vertiports}, seed 0)")
    return str(out)


def measure_point(
    agents: int, vertiports: int, num_envs: int, nearest: bool, seconds: float, maps: Path, threads: int = 2
) -> dict:
    """One point, in this process: the rate of the whole loop and the peak memory it took."""
    import torch

    from uam_torchrl.env import EnvConfig, UAMEnv
    from uam_torchrl.env.actions import random_valid_action
    from uam_torchrl.env.config import ObservationConfig

    torch.set_num_threads(threads)
    map_file = _map_file(vertiports, maps)
    before_mib = _rss_mib()
    # The eager step: the scaling law of the tensor code itself (bench/env_throughput.py has the
    # compiled rows at the paper's size).
    config = EnvConfig(
        map_file=map_file,
        num_agents=agents,
        compile=False,
        observation=ObservationConfig(**NEAREST) if nearest else ObservationConfig(),
    )
    built = time.perf_counter()
    env = UAMEnv(config, num_envs=num_envs, seed=0)
    build_s = time.perf_counter() - built
    generator = torch.Generator().manual_seed(0)
    td = env.reset()

    def run(steps: int) -> float:
        nonlocal td
        start = time.perf_counter()
        for _ in range(steps):
            td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
            _, td = env.step_and_maybe_reset(td)
        return time.perf_counter() - start

    first = run(3)  # warm-up, and a first guess of the step time
    steps = max(3, min(2_000, int(seconds / max(first / 3, 1e-6))))
    best_s = min(run(steps) for _ in range(3))
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "agents": agents,
        "vertiports": vertiports,
        "num_envs": num_envs,
        "nearest": nearest,
        "obs_size": env.obs_layout.size,
        "state_size": env.state_layout.size,
        "steps": steps,
        "step_ms": 1e3 * best_s / steps,
        "agent_steps_per_s": steps * num_envs * agents / best_s,
        "peak_mib": peak_mib - before_mib,
        "build_s": build_s,
    }


def measure_training(agents: int, maps: Path, iterations: int = 2, slots: int = 2_000, threads: int = 2) -> dict:
    """commnet_mappo on the 20-site city with the k-nearest observation: agent-frames/s of training,
    num_envs = slots / agents (at least 2)."""
    import csv

    import torch

    from uam_torchrl.config import to_run_config
    from uam_torchrl.train import train

    torch.set_num_threads(threads)
    num_envs = max(2, slots // agents)
    run = to_run_config(
        {
            "algo": {"name": "commnet_mappo"},
            # PPO with one mini-batch per epoch and no entropy term: the work this figure has always measured.
            "trainer": {"name": "ppo", "minibatches": 1, "entropy_coeff": 0.0},
            "actor": {"name": "commnet"},
            "critic": {"name": "centralized"},
            "train": {"episodes": iterations * num_envs, "num_envs": num_envs},
            "env": {"map_file": _map_file(20, maps), "num_agents": agents, "observation": NEAREST},
            "logger": {"wandb": False},
            "eval": {"episodes": 1, "num_envs": 1, "video": False},
            "seed": 0,
        }
    )
    with tempfile.TemporaryDirectory() as run_dir:
        train(run, run_dir)
        with open(Path(run_dir) / TRAIN_LOG) as f:
            rows = list(csv.DictReader(f))
    last = rows[-1]  # the first iteration also pays for warm-up
    return {
        "agents": agents,
        "vertiports": 20,
        "num_envs": num_envs,
        "episode_steps": 120,
        "agent_frames_per_s": float(last["agent_frames_per_s"]),
        "collect_s": float(last["collect_s"]),
        "update_s": float(last["update_s"]),
    }


TERMS = ("per step", "per aircraft", "per aircraft pair", "per aircraft x vertiport", "per vertiport")


def _fit(points: list[dict], value: str) -> dict:
    """value = c0 + B·(c1·J + c2·J² + c3·J·N + c4·N), B = num_envs, fitted by least squares on the
    relative error (the points span four orders of magnitude); a term whose coefficient comes out
    negative is dropped and the rest refitted. Returns each term's coefficient (value units)."""
    import numpy as np

    rows = [p for p in points if p.get(value, 0) > 0]
    if len(rows) < len(TERMS):
        return {}

    def features(p):
        b, j, n = p["num_envs"], p["agents"], p["vertiports"]
        return [1.0, b * j, b * j * j, b * j * n, b * n]

    x = np.array([features(p) for p in rows]) / np.array([[p[value]] for p in rows])
    y = np.ones(len(rows))
    kept = list(range(len(TERMS)))
    while True:
        coef, *_ = np.linalg.lstsq(x[:, kept], y, rcond=None)
        if (coef >= 0).all() or len(kept) == 1:
            break
        kept.pop(int(np.argmin(coef)))
    full = dict.fromkeys(TERMS, 0.0)
    full.update({TERMS[k]: float(c) for k, c in zip(kept, coef)})
    predicted = np.array([sum(c * f for c, f in zip(full.values(), features(p))) for p in rows])
    full["max_relative_error"] = float(np.max(np.abs(predicted / np.array([p[value] for p in rows]) - 1)))
    return full


def _agents_at(fit: dict, limit: float, num_envs: int = 1, vertiports: int = 20) -> float:
    """The J at which the fitted value reaches ``limit`` (one environment on N vertiports)."""
    a = num_envs * fit["per aircraft pair"]
    b = num_envs * (fit["per aircraft"] + fit["per aircraft x vertiport"] * vertiports)
    c = fit["per step"] + num_envs * fit["per vertiport"] * vertiports - limit
    if a > 0:
        return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    return -c / b if b > 0 else math.inf


def _slope(points: list[dict], value: str, nearest: bool, vertiports: int) -> float | None:
    """log-log slope of value per environment between the two largest fleets."""
    line = sorted(
        (p for p in points if p["nearest"] == nearest and p["vertiports"] == vertiports and value in p),
        key=lambda p: p["agents"],
    )[-2:]
    if len(line) < 2:
        return None
    (p, q) = line
    return math.log((q[value] / q["num_envs"]) / (p[value] / p["num_envs"])) / math.log(q["agents"] / p["agents"])


def _subprocess(args: list[str]) -> dict:
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args], capture_output=True, text=True)
    if done.returncode != 0:
        return {"error": (done.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def _figure(points: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for nearest, style in ((False, "-"), (True, "--")):
        for n, colour in zip(sorted({p["vertiports"] for p in points}), ("C0", "C1", "C2")):
            line = sorted(
                (p for p in points if p["vertiports"] == n and p["nearest"] == nearest and "step_ms" in p),
                key=lambda p: p["agents"],
            )
            if not line:
                continue
            label = f"N = {n}{', k-nearest' if nearest else ''}"
            for axis, key in ((left, "step_ms"), (right, "peak_mib")):  # per environment
                per_env = [p[key] / p["num_envs"] for p in line]
                axis.plot([p["agents"] for p in line], per_env, style, color=colour, marker="o", label=label)
    for axis, title in ((left, "time per environment-step (ms)"), (right, "peak memory per environment (MiB)")):
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("aircraft J")
        axis.set_title(title)
        axis.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def _measure_all(args) -> tuple[list[dict], list[dict]]:
    """Every point and training row, each in its own process."""
    points, training = [], []
    with tempfile.TemporaryDirectory() as maps:
        for n in args.vertiports:
            _map_file(n, Path(maps))  # generated once, outside the timed points
        for nearest in (False, True):
            for n in args.vertiports:
                for j in args.agents:
                    b = max(1, args.agent_slots // j)
                    point = _subprocess(
                        [
                            "--seconds",
                            str(args.seconds),
                            "--threads",
                            str(args.threads),
                            "--point",
                            str(j),
                            str(n),
                            str(b),
                            "1" if nearest else "0",
                            maps,
                        ]
                    )
                    point.update(agents=j, vertiports=n, num_envs=b, nearest=nearest)
                    points.append(point)
                    shown = (
                        f"{point['agent_steps_per_s'] / 1e6:6.3f} M agent-steps/s, {point['step_ms']:8.1f} ms "
                        f"a step, {point['peak_mib']:7.0f} MiB"
                        if "error" not in point
                        else point["error"]
                    )
                    print(
                        f"J={j:5d} N={n:4d} envs={b:5d} {'k-nearest' if nearest else 'paper    '}: {shown}", flush=True
                    )
        for j in args.train_agents:
            row = _subprocess(
                ["--train-point", str(j), maps, "--train-slots", str(args.train_slots), "--threads", str(args.threads)]
            )
            row.setdefault("agents", j)
            training.append(row)
            print(
                f"commnet_mappo J={j}: "
                + (f"{row['agent_frames_per_s']:,.0f} agent-frames/s" if "error" not in row else row["error"]),
                flush=True,
            )
    return points, training


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[10, 30, 100, 300, 1000])
    parser.add_argument("--vertiports", type=int, nargs="+", default=[5, 20, 100])
    parser.add_argument("--agent-slots", type=int, default=40_960, help="num_envs × J at every point")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--train-agents", type=int, nargs="*", default=[10, 100, 1000])
    parser.add_argument("--train-slots", type=int, default=2_000, help="num_envs × J of each training row")
    # 2: what every figure of bench/results/scale.json was measured with; 1 where cores are shared (the tests).
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads of each point's process")
    parser.add_argument("--out", type=Path, default=RESULTS / "scale.json")
    summarize_help = "rewrite the fits, table and figure of an earlier --out JSON without measuring"
    parser.add_argument("--summarize", type=Path, default=None, help=summarize_help)
    parser.add_argument("--point", nargs=5, help=argparse.SUPPRESS)  # J N num_envs nearest maps_dir (internal)
    parser.add_argument("--train-point", nargs=2, help=argparse.SUPPRESS)  # J maps_dir (internal)
    args = parser.parse_args(argv)
    if args.point:
        j, n, b, nearest, maps = args.point
        print(json.dumps(measure_point(int(j), int(n), int(b), nearest == "1", args.seconds, Path(maps), args.threads)))
        return 0
    if args.train_point:
        j, maps = args.train_point
        print(json.dumps(measure_training(int(j), Path(maps), slots=args.train_slots, threads=args.threads)))
        return 0
    if args.threads < 1:
        parser.error(f"--threads = {args.threads} is not allowed; expected an integer >= 1")
    for name in ("agents", "vertiports", "train_agents"):
        bad = [v for v in getattr(args, name) if v < (2 if name == "vertiports" else 1)]
        if bad:
            parser.error(
                f"--{name.replace('_', '-')} = {bad} is not allowed; expected integers >= "
                f"{2 if name == 'vertiports' else 1}"
            )
    if args.summarize is not None:
        earlier = json.loads(args.summarize.read_text())
        points, training = earlier["points"], earlier["training"]
        args.vertiports = sorted({p["vertiports"] for p in points})
    else:
        points, training = _measure_all(args)
    fits = {
        f"{'nearest' if k else 'paper'}_{value}": _fit([p for p in points if p["nearest"] == k], value)
        for k in (False, True)
        for value in ("step_ms", "peak_mib")
    }
    limit = {}
    for k in (False, True):
        fit = fits[f"{'nearest' if k else 'paper'}_peak_mib"]
        if fit:  # the fleet whose peak memory fills the machine, one environment on 20 vertiports
            limit["nearest" if k else "paper"] = {
                "agents_at_24_gib_one_env_n20": round(_agents_at(fit, MACHINE_GIB * 1024))
            }
    slopes = {
        f"{'nearest' if k else 'paper'}_{value}_n{n}": _slope(points, value, k, n)
        for k in (False, True)
        for value in ("step_ms", "peak_mib")
        for n in args.vertiports
    }
    report = {
        "points": points,
        "training": training,
        "fits": fits,
        "memory_limit": limit,
        "slopes": slopes,
        "agent_slots": args.agent_slots,
        "machine": platform.machine(),
        "date": time.strftime("%Y-%m-%d"),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    _figure(points, args.out.with_suffix(".png"))
    lines = [
        "| J | N | num_envs | observation | obs size | agent-steps/s | ms per step | peak MiB |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in points:
        if "error" in p:
            lines.append(
                f"| {p['agents']} | {p['vertiports']} | {p['num_envs']} | "
                f"{'k-nearest' if p['nearest'] else 'paper'} | – | {p['error']} | | |"
            )
        else:
            lines.append(
                f"| {p['agents']} | {p['vertiports']} | {p['num_envs']} | "
                f"{'k-nearest' if p['nearest'] else 'paper'} | {p['obs_size']} | "
                f"{p['agent_steps_per_s'] / 1e6:.3f} M | {p['step_ms']:.1f} | {p['peak_mib']:.0f} |"
            )
    lines += [
        "",
        "Fits, value = c0 + num_envs × (c1·J + c2·J² + c3·J·N + c4·N):",
        "",
        "| fit | " + " | ".join(TERMS) + " | largest error |",
        "|---|" + "---|" * (len(TERMS) + 1),
    ]
    for name, fit in fits.items():
        if fit:
            lines.append(
                f"| {name} | "
                + " | ".join(f"{fit[t]:.3g}" for t in TERMS)
                + f" | {100 * fit['max_relative_error']:.0f} % |"
            )
    lines += [
        "",
        "log-log slope per environment between the two largest fleets: "
        + ", ".join(f"{k} {v:.2f}" for k, v in slopes.items() if v is not None),
        "",
        "Fleet that fills 24 GiB (one environment, N = 20, from the memory fit): "
        + ", ".join(f"{k} J ≈ {v['agents_at_24_gib_one_env_n20']:,}" for k, v in limit.items()),
    ]
    lines += ["", "| commnet_mappo J | num_envs | agent-frames/s | collect s | update s |", "|---|---|---|---|---|"]
    for row in training:
        if "error" in row:
            lines.append(f"| {row['agents']} | | {row['error']} | | |")
        else:
            lines.append(
                f"| {row['agents']} | {row['num_envs']} | {row['agent_frames_per_s']:,.0f} | "
                f"{row['collect_s']:.1f} | {row['update_s']:.1f} |"
            )
    args.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"-> {args.out}, {args.out.with_suffix('.md')}, {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

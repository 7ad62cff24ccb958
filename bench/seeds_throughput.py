"""Seeds per core-hour when S seeds train together in one process (`run.py seeds=[...]`), against
one seed per process, for every trainer:

    python bench/seeds_throughput.py [--algos commnet_ctde,hybrid,dnn,iac,commnet_mappo,dqn]
                                     [--seeds 1,2,5,10] [--iterations 3] [--untimed 1] [--repeats 2]
                                     [--threads 1] [--device cpu] [--compile-step]

Each point trains through the same code path as run.py (train(), CSV logger, no evaluation video)
for ``--iterations`` of the paper's iterations (64 episodes each; Algorithm 1's 640 gradient
steps for the TD learners), S = 1 as `run.py seed=0` runs and S > 1 as `seeds=[0..S-1]`, and
times the iterations after the first ``--untimed`` (train_log.csv's collect_s and update_s: the collection of
every seed's episodes and the update of every seed). seed-iterations per second = S × iterations /
time; the gain is that over S = 1's, measured in the same process one point after the other, and
the whole series of points ``--repeats`` times (the machine's speed drifts by tens of % over
minutes: each repeat's gain is against the S = 1 point just before it, and the table gives the
median and each repeat's). With
``--threads 1`` (as make paper runs each job) a process is one core, so the gain is the gain in
seeds per core-hour. ``--device cuda`` runs every point and the profile on the GPU (``device=cuda``,
each timed phase ended by a CUDA synchronisation): the gain is then in seeds per GPU-hour.
``--compile-step`` adds to the profile the forward and backward of the loss through
``torch.compile`` (Inductor), stacked and for one seed. Run it with nothing else on the machine.
Prints the table and writes bench/results/seeds_throughput.{json,md}.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import tempfile
import time
from pathlib import Path

import torch
from _presets import run_preset
from _report import RESULTS, at_least, report_header, write_report

from uam_torchrl.algorithms.base import total_loss
from uam_torchrl.config import EvalConfig, LoggerConfig, TrainConfig
from uam_torchrl.rundir import TRAIN_LOG, seed_dir
from uam_torchrl.train import train

TARGET = {"commnet_ctde": 2.5, "hybrid": 2.5, "dnn": 2.5}  # issue #27: seeds per core-hour at S = 10


def measure(algo: str, seeds: int, iterations: int, num_envs: int, untimed: int = 1, device: str = "cpu") -> dict:
    """Seconds per iteration (collection and update) of ``seeds`` seeds of ``algo`` on ``device``,
    after the first ``untimed`` of ``iterations``, and whether the seeds' update was one stacked step
    or seed by seed (``Algorithm.together``). train() reads every iteration's logs from the device
    before it times the next, so its times hold on a GPU too."""
    together = f"seeds=[{','.join(map(str, range(seeds)))}]"
    run = run_preset([f"algo={algo}", "seed=0" if seeds == 1 else together, f"device={device}"])
    from uam_torchrl.algorithms import build_algorithm
    from uam_torchrl.env import UAMEnv

    probe = [build_algorithm(run, UAMEnv(run.env, num_envs=1, device=run.device, seed=0)) for _ in range(min(seeds, 2))]
    stacked = seeds > 1 and type(probe[0]).together(probe) is not None
    run.train = TrainConfig(episodes=iterations * num_envs, num_envs=num_envs, checkpoint_every=10_000)
    run.logger, run.eval = LoggerConfig(), EvalConfig(episodes=2, num_envs=2, video=False)
    with tempfile.TemporaryDirectory() as run_dir:
        train(run, run_dir)
        log = Path(run_dir) / TRAIN_LOG if seeds == 1 else seed_dir(run_dir, 0) / TRAIN_LOG
        with open(log) as f:
            rows = list(csv.DictReader(f))[untimed:]  # the first iteration warms up
    collect = sum(float(r["collect_s"]) for r in rows) / len(rows)
    update = sum(float(r["update_s"]) for r in rows) / len(rows)
    return {
        "seeds": seeds,
        "update": "stacked" if stacked else ("seed by seed" if seeds > 1 else "single run"),
        "collect_s_per_iteration": collect,
        "update_s_per_iteration": update,
        "seed_iterations_per_s": seeds / (collect + update),
        "updates_per_iteration": int(rows[-1]["updates"]) // iterations,
    }


def median_point(repeats: list[dict]) -> dict:
    """One point of several repeats: the median of each timing and of the gains, each repeat's gain
    taken against the S = 1 point measured just before it (the machine's speed drifts over minutes)."""
    point = dict(repeats[0])
    for key in ("collect_s_per_iteration", "update_s_per_iteration", "seed_iterations_per_s", "gain"):
        point[key] = statistics.median(r[key] for r in repeats)
    point["repeats"] = [
        {key: r[key] for key in ("collect_s_per_iteration", "update_s_per_iteration", "gain")} for r in repeats
    ]
    return point


def seeded_draws(algo: str, seeds: int, device: str = "cpu") -> tuple[list, list[dict]]:
    """``seeds`` seeds of ``algo`` on one env on ``device``, seed k's algorithm built as `seed=k`
    builds it, and each seed's mini-batch columns (``TDActorCritic.draws``) drawn in its own stream
    from its block of one rollout (4 environments per seed)."""
    from uam_torchrl.algorithms import build_algorithm
    from uam_torchrl.env import UAMEnv
    from uam_torchrl.seeds import Stream, generators
    from uam_torchrl.train import seed_run

    run = run_preset([f"algo={algo}", f"device={device}"])
    env = UAMEnv(run.env, num_envs=seeds * 4, device=run.device, seed=list(range(seeds)))
    algos, streams = [], []
    for seed in range(seeds):
        torch.manual_seed(seed)
        algos.append(build_algorithm(seed_run(run, seed), env))
        streams.append(Stream.current(generators(run.device)))
    batch = env.rollout(env.num_steps, policy=algos[0].policy, break_when_any_done=False)
    columns = []
    for algo_k, stream, part in zip(algos, streams, batch.split(4)):
        with stream:
            columns.append(algo_k.draws(part))
    return algos, columns


def step_phases(algo: str, seeds: int, steps: int = 40, device: str = "cpu", compile_step: bool = False) -> dict:
    """Where a stacked gradient step of ``seeds`` seeds spends its time on ``device`` (ms per step,
    best of 3 rounds of ``steps``, each round ended by a synchronisation on a GPU): the vmapped
    forward of the loss, forward and backward, the per-seed clipping and the fused Adam step; beside
    one seed's own step (forward, forward and backward, optimize: clipping and Adam) on the same
    mini-batch. ``compile_step``: also both forwards and backwards through ``torch.compile``, and the
    seconds their first call took (the compile)."""
    from uam_torchrl.algorithms.stacked_td import StackedTD

    algos, columns = seeded_draws(algo, seeds, device)
    sample = {key: torch.stack([c[key][0] for c in columns]) for key in columns[0]}
    own = {key: c[0] for key, c in columns[0].items()}
    stacked = StackedTD(algos)

    def clear():
        for tensor in stacked.params.values():
            tensor.grad = None
        algos[0].actor_optimizer.zero_grad(set_to_none=True)
        algos[0].critic_optimizer.zero_grad(set_to_none=True)

    def stacked_loss(batch):
        return total_loss(stacked.losses(batch)).sum()

    def single_loss(batch):
        return total_loss(algos[0].losses(batch)).sum()

    def backward():
        stacked_loss(sample).backward()

    def clip():
        stacked._clip(stacked.parts["actor"][0])
        stacked._clip(stacked.parts["critic"][0])

    def adam():
        for optimizer in stacked.optimizers.values():
            optimizer.step()

    stacked_gemms = _recorded_gemms(backward)
    single_gemms = _recorded_gemms(lambda: single_loss(own).backward())
    clear()
    phases = {
        "stacked forward": lambda: stacked.losses(sample),
        "stacked forward + backward": lambda: (clear(), backward()),
        "stacked clip (per seed)": lambda: clip(),
        "stacked Adam (fused)": lambda: adam(),
        "whole stacked step": lambda: stacked._step(sample),
        "one seed's forward": lambda: algos[0].losses(own),
        "one seed's forward + backward": lambda: (clear(), single_loss(own).backward()),
        "one seed's whole step": lambda: algos[0]._step(own),
        # The matrix products of a forward + backward replayed alone, with their shapes and strides:
        # what the step would cost if everything else in it were free.
        "stacked GEMMs alone": lambda: _replay(stacked_gemms),
        "one seed's GEMMs alone": lambda: _replay(single_gemms),
    }
    on_cpu = torch.device(device).type == "cpu"
    synchronize = (lambda: None) if on_cpu else (lambda: torch.accelerator.synchronize(torch.device(device)))
    result = {}
    if compile_step:
        for phase, compile_key, loss, batch in (
            ("stacked forward + backward, torch.compile", "stacked compile s", stacked_loss, sample),
            ("one seed's forward + backward, torch.compile", "one seed compile s", single_loss, own),
        ):
            compiled = torch.compile(loss)
            start = time.perf_counter()
            clear()
            compiled(batch).backward()  # the compile
            synchronize()
            result[compile_key] = time.perf_counter() - start
            phases[phase] = lambda compiled=compiled, batch=batch: (clear(), compiled(batch).backward())
    clear()
    backward()  # gradients for the clip and Adam timings
    for name, phase in phases.items():
        phase()
        best = float("inf")
        for _ in range(3):
            synchronize()
            start = time.perf_counter()
            for _ in range(steps):
                phase()
            synchronize()
            best = min(best, (time.perf_counter() - start) / steps * 1e3)
        result[name] = best
    result["stacked MFLOP"] = sum(_flops(call) for call in stacked_gemms) / 1e6
    result["one seed's MFLOP"] = sum(_flops(call) for call in single_gemms) / 1e6
    return result


GEMMS = ("mm", "bmm", "addmm", "baddbmm")


def _recorded_gemms(work) -> list[tuple]:
    """The matrix products ``work()`` runs, as (op, its tensor arguments with their strides, the
    other arguments), read below autograd and vmap (a dispatch mode sees the batched products)."""
    from torch.utils._python_dispatch import TorchDispatchMode

    gemms = {getattr(torch.ops.aten, name).default for name in GEMMS}
    calls = []

    class Record(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            if func in gemms:
                tensors = [a.detach() for a in args[:3] if torch.is_tensor(a)]
                calls.append((func, tensors, dict(kwargs or {})))
            return func(*args, **(kwargs or {}))

    with Record():
        work()
    return calls


def _replay(calls) -> None:
    for func, tensors, kwargs in calls:
        func(*tensors, **kwargs)


def _flops(call) -> int:
    """2 x multiply-adds of one recorded product (the bias addition of addmm/baddbmm not counted)."""
    func, tensors, _ = call
    a, b = tensors[-2], tensors[-1]
    batch = a.shape[0] if a.dim() == 3 else 1
    return 2 * batch * a.shape[-2] * a.shape[-1] * b.shape[-1]


def table(report: dict) -> str:
    lines = [
        f"Seeds trained together (`python bench/seeds_throughput.py`, {report['date']}, "
        f"{report.get('cpu', 'CPU not recorded')}, {_device_text(report)}torch {report['torch']}, "
        f"{report['threads']} thread(s), {report['iterations']} iterations of {report['num_envs']} episodes per point, "
        f"the first {report.get('untimed', 1)} not timed; "
        f"the median of {report.get('repeats', 1)} repeat(s), S = 1 first in each, "
        "each repeat's gain in brackets):",
        "",
        "| trainer | S | update | s per iteration (collect + update) | collect share | seed-iterations per s | "
        f"seeds per {'core' if report.get('device', 'cpu') == 'cpu' else 'GPU'}-hour vs S = 1 |",
        "|---|---|---|---|---|---|---|",
    ]
    for algo, points in report["algorithms"].items():
        base = points[0]["seed_iterations_per_s"]
        for point in points:
            gain = point.get("gain", point["seed_iterations_per_s"] / base)
            each = [r["gain"] for r in point.get("repeats", [])]
            if len(each) > 1 and point["seeds"] > 1:
                gain_text = f"{gain:.2f}× ({', '.join(f'{g:.2f}' for g in each)})"
            else:
                gain_text = f"{gain:.2f}×"
            total = point["collect_s_per_iteration"] + point["update_s_per_iteration"]
            lines.append(
                f"| {algo} | {point['seeds']} | {point['update']} | {total:.2f} "
                f"({point['collect_s_per_iteration']:.2f} + "
                f"{point['update_s_per_iteration']:.2f}) | {point['collect_s_per_iteration'] / total:.0%} | "
                f"{point['seed_iterations_per_s']:.3f} | {gain_text} |"
            )
    for algo, phases in report.get("step_phases", {}).items():
        seeds = report["step_phases_seeds"]
        lines += [
            "",
            f"Where one gradient step of {algo} goes (`--profile`, ms per step, best of 3 rounds of 40 steps, "
            f"S = {seeds} stacked against one seed's own step on the same mini-batch):",
            "",
            "| phase | ms per step | ms per seed-step |",
            "|---|---|---|",
        ]
        flops = {"stacked": phases.get("stacked MFLOP"), "one seed's": phases.get("one seed's MFLOP")}
        if flops["stacked"]:
            lines[-2] = lines[-2].replace("| ms per seed-step |", "| ms per seed-step | GFLOP/s of its products |")
            lines[-1] += "---|"
        for name, ms in phases.items():
            if name.endswith(("MFLOP", "compile s")):
                continue
            stacked = name.startswith("stacked") or name.startswith("whole")
            per_seed = ms / seeds if stacked else ms
            row = f"| {name} | {ms:.2f} | {per_seed:.2f} |"
            mflop = flops["stacked" if stacked else "one seed's"]
            if mflop and ("backward" in name or "whole" in name or "GEMMs" in name):
                row += f" {mflop / ms:.1f} |"
            elif mflop:
                row += " |"
            lines.append(row)
        if "stacked compile s" in phases:
            lines += [
                "",
                f"torch.compile's first forward and backward (the compile) took {phases['stacked compile s']:.1f} s "
                f"stacked and {phases['one seed compile s']:.1f} s for one seed.",
            ]
        if flops["stacked"] and "stacked GEMMs alone" in phases:
            lines += ["", _gemm_bound(report, algo, phases, seeds)]
    return "\n".join(lines) + "\n"


def _device_text(report: dict) -> str:
    """The GPU a report ran on, for its header (nothing for a CPU run)."""
    if report.get("device", "cpu") == "cpu":
        return ""
    return f"on {report['device']}" + (f" ({report['gpu']})" if "gpu" in report else "") + ", "


def _gemm_bound(report: dict, algo: str, phases: dict, seeds: int) -> str:
    """The most that stacking can gain on this core when every non-GEMM cost of the update were free:
    the S = 1 point's time over (S's collection per seed + its updates' GEMMs alone per seed)."""
    points = {point["seeds"]: point for point in report["algorithms"].get(algo, [])}
    if 1 not in points or seeds not in points:
        return ""
    unit = "core" if report.get("device", "cpu") == "cpu" else "GPU"
    one, many = points[1], points[seeds]
    single_s = one["collect_s_per_iteration"] + one["update_s_per_iteration"]
    gemm_s = many["updates_per_iteration"] * phases["stacked GEMMs alone"] / 1e3 / seeds
    floor = many["collect_s_per_iteration"] / seeds + gemm_s
    whole_s = many["updates_per_iteration"] * phases["whole stacked step"] / 1e3 / seeds
    target = ""
    # The step time the target (seeds per core-hour at S = 10) leaves, beside the step as trained and profiled.
    if algo in TARGET and seeds == 10 and unit == "core":
        steps = many["updates_per_iteration"]
        allowed_ms = (single_s * seeds / TARGET[algo] - many["collect_s_per_iteration"]) / steps * 1e3
        trained_ms = many["update_s_per_iteration"] / steps * 1e3
        target = (
            f" The target's {TARGET[algo]}x leaves a stacked step {allowed_ms:.2f} ms with the collection as "
            f"measured; it took {trained_ms:.2f} ms in training and {phases['whole stacked step']:.2f} in the "
            f"profile, its products alone {phases['stacked GEMMs alone']:.2f}."
        )
    return (
        f"A stacked step's matrix products ({phases['stacked MFLOP'] / seeds:.1f} MFLOP per seed-step, "
        f"{phases['stacked GEMMs alone']:.2f} ms replayed alone at S = {seeds}) cost {gemm_s:.2f} s per "
        f"seed-iteration of {many['updates_per_iteration']} steps, the whole stacked step {whole_s:.2f} s. "
        f"With everything but those products free and the collection as measured "
        f"({many['collect_s_per_iteration'] / seeds:.2f} s per seed), a seed-iteration would take {floor:.2f} s "
        f"against S = 1's {single_s:.2f} s: at most {single_s / floor:.2f}x the seeds per {unit}-hour on this {unit}."
        + target
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", default="commnet_ctde,hybrid,dnn,iac,commnet_mappo,dqn")
    parser.add_argument("--seeds", default="1,2,5,10")
    parser.add_argument("--iterations", type=int, default=3, help="per point, --untimed of them first")
    parser.add_argument(
        "--untimed",
        type=int,
        default=1,
        help="iterations not timed at the start of each point: 1 warms up; 7 fills the replay of the TD "
        "learners (50 000 transitions, 7 680 an iteration), as 79 of a run's 86 iterations have it",
    )
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:<index>, as run.py's device=")
    parser.add_argument(
        "--compile-step",
        action="store_true",
        help="the profile also times the loss's forward and backward through torch.compile (Inductor)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=2,
        help="of every algorithm's points, S = 1 first each time; medians are reported",
    )
    parser.add_argument("--out", default=str(RESULTS / "seeds_throughput"))
    parser.add_argument(
        "--force-stacked",
        action="store_true",
        help="stack the update of every replayed TD learner, also where its critic says it does not pay (IAC)",
    )
    parser.add_argument(
        "--profile", default="commnet_ctde,iac", help="TD learners whose step is broken down at the largest S ('' none)"
    )
    args = parser.parse_args()
    at_least("--repeats", args.repeats, 1)
    if args.untimed < 1 or args.iterations <= args.untimed:
        raise SystemExit(
            f"--iterations {args.iterations} --untimed {args.untimed} is not allowed: "
            "expected --untimed >= 1 (the first iteration warms up) and --iterations > --untimed"
        )
    from uam_torchrl.config import check_device

    try:
        check_device(args.device)
    except ValueError as error:
        raise SystemExit(f"--device: {error}") from None
    torch.set_num_threads(args.threads)
    if args.force_stacked:
        from uam_torchrl.components import CriticConfig, IndependentCriticConfig

        IndependentCriticConfig.stacks = CriticConfig.stacks
    counts = [int(s) for s in args.seeds.split(",")]
    if counts[0] != 1:
        raise SystemExit(f"--seeds {args.seeds} is not allowed: the gain is against S = 1, which must come first")
    report = {
        **report_header("seeds_throughput", args.threads),
        "iterations": args.iterations,
        "untimed": args.untimed,
        "repeats": args.repeats,
        "num_envs": args.num_envs,
        "force_stacked": args.force_stacked,
        "device": args.device,
        "algorithms": {},
    }
    if args.device.startswith("cuda"):
        report["gpu"] = torch.cuda.get_device_name(torch.device(args.device))
    for algo in args.algos.split(","):
        repeats = []
        for repeat in range(args.repeats):
            points = []
            for seeds in counts:
                point = measure(algo, seeds, args.iterations, args.num_envs, args.untimed, args.device)
                alone = points[0] if points else point  # S = 1 of this repeat
                point["gain"] = point["seed_iterations_per_s"] / alone["seed_iterations_per_s"]
                points.append(point)
                print(
                    f"{algo} S={seeds} (repeat {repeat + 1}/{args.repeats}): {point['collect_s_per_iteration']:.2f} s "
                    f"collect + {point['update_s_per_iteration']:.2f} s update per iteration, "
                    f"{point['gain']:.2f}x seeds per core-hour",
                    flush=True,
                )
            repeats.append(points)
        points = [median_point([points[k] for points in repeats]) for k in range(len(counts))]
        report["algorithms"][algo] = points
        if algo in TARGET and counts[-1] == 10:
            report.setdefault("targets", {})[algo] = {
                "target": TARGET[algo],
                "measured": points[-1]["gain"],
            }
    profiled = [algo for algo in args.profile.split(",") if algo]
    if profiled:
        report["step_phases_seeds"] = counts[-1]
        report["step_phases"] = {
            algo: step_phases(algo, counts[-1], device=args.device, compile_step=args.compile_step) for algo in profiled
        }
    write_report(args.out, report, table(report))


if __name__ == "__main__":
    main()

"""Where a UAMEnv step spends its time on the CPU: per phase and per ATen operator (or, compiled,
per Inductor kernel).

    python bench/profile_env.py [--num-envs 4096] [--steps 30] [--compile]

Phases are timed with wall clocks around the simulator's phases (``UAMEnv._phase``: ``_fly`` and
``_finish``, and when eager their parts: ``_spend_energy``, ``_move``, ``_alight``; ``_board``,
``_geometry``, ``_check_safety``, ``_count``, ``_reward``, ``_observation``; the passenger
arrivals; the packing into a TensorDict) and around the whole ``_step``: cheap, accurate on a CPU. Operators come from
torch.profiler in a second pass, which adds its own overhead, so read its shares, not its
milliseconds. Prints both and writes them to bench/results/env_profile[_compiled].txt.
"""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile, record_function

from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.passengers import PassengerQueues

RESULTS = Path(__file__).parent / "results"


def _timed(seconds: dict[str, float], label_of, original):
    @functools.wraps(original)
    def timed(*args, **kwargs):
        label = label_of(*args)
        start = time.perf_counter()
        with record_function(label):
            result = original(*args, **kwargs)
        seconds[label] = seconds.get(label, 0.0) + time.perf_counter() - start
        return result

    return timed


def _instrument(seconds: dict[str, float], compiled: bool) -> None:
    # _phase by the name of the phase it runs; the parts of the phases only when eager (clock calls
    # inside what torch.compile traces would break its graph).
    UAMEnv._phase = _timed(seconds, lambda env, name, *args: f"phase {name}", UAMEnv._phase)
    if not compiled:
        for name in (
            "_spend_energy",
            "_move",
            "_alight",
            "_board",
            "_geometry",
            "_check_safety",
            "_count",
            "_reward",
            "_observation",
        ):
            setattr(UAMEnv, name, _timed(seconds, lambda *args, _n=name: f"  {_n}", getattr(UAMEnv, name)))
    for name in ("_step", "_pack"):
        setattr(UAMEnv, name, _timed(seconds, lambda *args, _n=name: f"UAMEnv.{_n}", getattr(UAMEnv, name)))
    for name in ("arrive", "expire"):
        setattr(
            PassengerQueues,
            name,
            _timed(seconds, lambda *args, _n=name: f"PassengerQueues.{_n}", getattr(PassengerQueues, name)),
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--compile", action="store_true", help="profile the compiled step (env.compile=true)")
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args()
    output = args.output or RESULTS / f"env_profile{'_compiled' if args.compile else ''}.txt"
    if args.compile:
        import torch._inductor.config as inductor_config

        inductor_config.cpp.enable_kernel_profile = True  # one profiler row per fused kernel

    seconds: dict[str, float] = {}
    _instrument(seconds, args.compile)
    env = UAMEnv(EnvConfig(compile=args.compile), num_envs=args.num_envs, seed=0)
    generator = torch.Generator().manual_seed(0)
    td = env.reset()

    def run(n: int) -> None:
        nonlocal td
        for _ in range(n):
            td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
            _, td = env.step_and_maybe_reset(td)

    run(130)  # warm-up, the compile, and a reset of every environment
    seconds.clear()
    run(args.steps)
    step_total = seconds["UAMEnv._step"]
    lines = [
        f"UAMEnv profile: num_envs={args.num_envs}, {args.steps} steps, {'compiled' if env.compiled else 'eager'}"
        f" step, torch {torch.__version__}, {torch.get_num_threads()} threads",
        "",
        f"{'phase (wall clock)':28s} {'ms/step':>9s} {'share of _step':>15s}",
    ]
    for label, total in sorted(seconds.items(), key=lambda kv: -kv[1]):
        lines.append(f"{label:28s} {total / args.steps * 1e3:9.2f} {total / step_total:14.0%}")
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        run(args.steps)
    events = prof.key_averages()
    lines += [
        "",
        "(_step includes every other row; resets run outside it)",
        "",
        "Operators (torch.profiler, a second pass of the same length):",
    ]
    lines.append(events.table(sort_by="self_cpu_time_total", row_limit=20, max_name_column_width=60))
    lines += ["", "Heaviest operator calls by input shape:"]
    lines.append(
        prof.key_averages(group_by_input_shape=True).table(
            sort_by="self_cpu_time_total", row_limit=15, max_name_column_width=60
        )
    )
    text = "\n".join(lines)
    print(text)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(text + "\n")
    print(f"wrote {output}")


if __name__ == "__main__":
    main()

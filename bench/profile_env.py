"""Where a UAMEnv step spends its time on the CPU: per phase and per ATen operator.

    python bench/profile_env.py [--num-envs 4096] [--steps 30]

Phases are timed with wall clocks around the simulator's methods (cheap, accurate on a CPU);
operators with torch.profiler in a second pass, which adds its own overhead, so read its shares,
not its milliseconds. Prints both and writes them to bench/results/env_profile.txt.
"""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile, record_function

from uam_torchrl.env import UAMEnv
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.passengers import PassengerQueues

RESULTS = Path(__file__).parent / "results" / "env_profile.txt"
PHASES = {
    UAMEnv: ("_step", "_geometry", "_action_mask", "_observe"),
    PassengerQueues: ("arrive", "expire", "board"),
}


def _instrument(seconds: dict[str, float]) -> None:
    for cls, names in PHASES.items():
        for name in names:
            original = getattr(cls, name)
            label = f"{cls.__name__}.{name}"
            seconds[label] = 0.0

            @functools.wraps(original)
            def timed(*args, __original=original, __label=label, **kwargs):
                start = time.perf_counter()
                with record_function(__label):
                    result = __original(*args, **kwargs)
                seconds[__label] += time.perf_counter() - start
                return result

            setattr(cls, name, timed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()

    seconds: dict[str, float] = {}
    _instrument(seconds)
    env = UAMEnv(num_envs=args.num_envs, seed=0)
    generator = torch.Generator().manual_seed(0)
    td = env.reset()

    def run(n: int) -> None:
        nonlocal td
        for _ in range(n):
            td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
            _, td = env.step_and_maybe_reset(td)

    run(10)
    seconds.update(dict.fromkeys(seconds, 0.0))
    run(args.steps)
    step_total = seconds["UAMEnv._step"]
    lines = [f"UAMEnv profile: num_envs={args.num_envs}, {args.steps} steps, torch {torch.__version__}, "
             f"{torch.get_num_threads()} threads", "", f"{'phase (wall clock)':28s} {'ms/step':>9s} {'share of _step':>15s}"]
    for label, total in sorted(seconds.items(), key=lambda kv: -kv[1]):
        lines.append(f"{label:28s} {total / args.steps * 1e3:9.2f} {total / step_total:14.0%}")
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        run(args.steps)
    events = prof.key_averages()
    lines += ["", "(_observe includes _action_mask; _step includes everything else)", "",
              "Operators (torch.profiler, a second pass of the same length):"]
    lines.append(events.table(sort_by="self_cpu_time_total", row_limit=20))
    lines += ["", "Heaviest operator calls by input shape:"]
    lines.append(prof.key_averages(group_by_input_shape=True).table(sort_by="self_cpu_time_total", row_limit=15))
    text = "\n".join(lines)
    print(text)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()

"""Where a UAMEnv step spends its time: per phase and per ATen operator.

    python bench/profile_env.py [--num-envs 4096] [--steps 30]

Wraps the simulator's phases in torch.profiler record_function ranges, profiles ``--steps``
steps driven by random valid actions, prints both tables and writes them to
bench/results/env_profile.txt. Profiling adds overhead: read the shares, not the absolute times.
"""

from __future__ import annotations

import argparse
import functools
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


def _instrument() -> None:
    for cls, names in PHASES.items():
        for name in names:
            original = getattr(cls, name)

            @functools.wraps(original)
            def timed(*args, __original=original, __label=f"{cls.__name__}.{name}", **kwargs):
                with record_function(__label):
                    return __original(*args, **kwargs)

            setattr(cls, name, timed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()

    _instrument()
    env = UAMEnv(num_envs=args.num_envs, seed=0)
    generator = torch.Generator().manual_seed(0)
    td = env.reset()

    def run(n: int) -> None:
        nonlocal td
        for _ in range(n):
            td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
            _, td = env.step_and_maybe_reset(td)

    run(10)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        run(args.steps)
    events = prof.key_averages()
    step_total = next(e.cpu_time_total for e in events if e.key == "UAMEnv._step")
    lines = [f"UAMEnv profile: num_envs={args.num_envs}, {args.steps} steps, torch {torch.__version__}, "
             f"{torch.get_num_threads()} threads", "", f"{'phase':28s} {'ms/step':>9s} {'share of _step':>15s}"]
    for e in sorted((e for e in events if e.key.startswith(("UAMEnv.", "PassengerQueues."))),
                    key=lambda e: -e.cpu_time_total):
        lines.append(f"{e.key:28s} {e.cpu_time_total / args.steps / 1e3:9.2f} {e.cpu_time_total / step_total:14.0%}")
    lines += ["", "(_observe includes _action_mask; _step includes everything else)", ""]
    lines.append(events.table(sort_by="self_cpu_time_total", row_limit=20))
    text = "\n".join(lines)
    print(text)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()

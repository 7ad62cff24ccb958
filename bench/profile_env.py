"""Where a UAMEnv step spends its time on the CPU: per phase and per ATen operator (or, compiled,
per Inductor kernel).

    python bench/profile_env.py [--num-envs 4096] [--steps 30] [--compile] [--output PATH]

Phases are timed with wall clocks around what ``UAMEnv._step`` calls (STEP_PARTS below): the input
checks, the two tensor phases (``UAMEnv._phase``: ``_fly`` and ``_finish``) and, when eager, their
parts (``_spend_energy``, ``_move``, ``_alight``; ``_board``, ``_geometry``, ``_check_safety``,
``_count``, ``_reward``, ``_observation`` and the observation's own parts), the passenger arrivals,
and the packing into a TensorDict (``observation.pack``); a reset's, when the window holds one, is a
row beside ``_step``. Cheap, accurate on a CPU. Operators come from torch.profiler in a second pass,
which adds its own overhead, so read its shares, not its milliseconds. Prints both and writes them
to bench/results/env_profile[_compiled].txt (or --output).
"""

from __future__ import annotations

import argparse
import functools
import time
from pathlib import Path
from types import ModuleType

import torch
from torch.profiler import ProfilerActivity, profile, record_function

from uam_torchrl.env import EnvConfig, UAMEnv, observation
from uam_torchrl.env.actions import random_valid_action
from uam_torchrl.env.passengers import PassengerQueues

RESULTS = Path(__file__).parent / "results"

# What a step and a reset call, as (owner, attribute, eager only). Looked up by name, all before
# any is wrapped, so a rename in the env stops this script with one line naming what is missing
# (not an AttributeError deep inside, as ``_pack`` gave when the packing moved to observation.py).
# Eager only: the parts inside a compiled phase, where a clock call would break torch.compile's
# graph (fullgraph=True: the env would fall back to its eager step).
STEP_PARTS: tuple[tuple[type | ModuleType, str, bool], ...] = (
    (UAMEnv, "_step", False),
    (UAMEnv, "_reset", False),
    (UAMEnv, "_action_indices", False),
    (UAMEnv, "_given_mask", False),
    (UAMEnv, "_phase", False),
    (UAMEnv, "_spend_energy", True),
    (UAMEnv, "_move", True),
    (UAMEnv, "_alight", True),
    (PassengerQueues, "arrive", False),
    (PassengerQueues, "expire", False),
    (UAMEnv, "_board", True),
    (UAMEnv, "_geometry", True),
    (UAMEnv, "_check_safety", True),
    (UAMEnv, "_count", True),
    (UAMEnv, "_reward", True),
    (UAMEnv, "_observation", True),
    (observation, "shared_features", True),
    (observation, "agent_observation", True),
    (UAMEnv, "_action_mask", True),
    (observation, "global_state", True),
    (observation, "info", True),
    (observation, "pack", False),
)


def _owner_name(owner: type | ModuleType) -> str:
    return owner.__name__ if isinstance(owner, ModuleType) else f"{owner.__module__}.{owner.__qualname__}"


def _short(owner: type | ModuleType, name: str) -> str:
    return f"{owner.__name__.rsplit('.', 1)[-1]}.{name}"


class Timings:
    """Wall-clock seconds per row of the call tree (a path of labels: ``_geometry`` inside a step
    and inside a reset are two rows), and how often each wrapped attribute ran in the whole run."""

    def __init__(self) -> None:
        self.seconds: dict[tuple[str, ...], float] = {}  # insertion order: the order of first calls
        self.calls: dict[str, int] = {}
        self._path: tuple[str, ...] = ()

    def wrap(self, original, target: str, label_of):
        @functools.wraps(original)
        def timed(*args, **kwargs):
            self.calls[target] = self.calls.get(target, 0) + 1
            outer, self._path = self._path, (*self._path, label_of(*args))
            path = self._path
            self.seconds.setdefault(path, 0.0)  # at entry, so a parent's row comes before its parts
            start = time.perf_counter()
            try:
                with record_function(path[-1]):
                    return original(*args, **kwargs)
            finally:
                self.seconds[path] += time.perf_counter() - start
                self._path = outer

        return timed


def _instrument(timings: Timings, compiled: bool) -> None:
    parts = [(owner, name) for owner, name, eager_only in STEP_PARTS if not (compiled and eager_only)]
    missing = [f"{_owner_name(owner)}.{name}" for owner, name in parts if not hasattr(owner, name)]
    if missing:
        raise SystemExit(
            f"bench/profile_env.py: {', '.join(missing)} no longer exist{'s' if len(missing) == 1 else ''}; "
            "the env's step was renamed or moved: update STEP_PARTS in bench/profile_env.py to what "
            "UAMEnv._step calls now"
        )
    for owner, name in parts:
        target = _short(owner, name)
        if name == "_phase":  # by the name of the phase it runs
            label_of = lambda env, phase, *args: f"phase {phase}"  # noqa: E731
        else:
            label_of = lambda *args, _t=target: _t  # noqa: E731
        setattr(owner, name, timings.wrap(getattr(owner, name), target, label_of))


def _check_called(timings: Timings, compiled: bool) -> None:
    """Every wrapped attribute ran: one the step no longer calls (still defined, e.g. kept for
    another caller) would otherwise drop out of the table without a word."""
    expected = [_short(owner, name) for owner, name, eager_only in STEP_PARTS if not (compiled and eager_only)]
    idle = [target for target in expected if not timings.calls.get(target)]
    if idle:
        raise SystemExit(
            f"bench/profile_env.py: {', '.join(idle)} never ran in {sum(timings.calls.values())} timed calls; "
            "the env's step no longer calls it: update STEP_PARTS in bench/profile_env.py"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--compile", action="store_true", help="profile the compiled step (env.compile=true)")
    parser.add_argument("--output", type=Path, default=None)
    args = parser.parse_args(argv)
    output = args.output or RESULTS / f"env_profile{'_compiled' if args.compile else ''}.txt"
    if args.compile:
        import torch._inductor.config as inductor_config

        inductor_config.cpp.enable_kernel_profile = True  # one profiler row per fused kernel

    timings = Timings()
    _instrument(timings, args.compile)
    env = UAMEnv(EnvConfig(compile=args.compile), num_envs=args.num_envs, seed=0)
    generator = torch.Generator().manual_seed(0)
    td = env.reset()

    def run(n: int) -> None:
        nonlocal td
        for _ in range(n):
            td["agents", "action"] = random_valid_action(td["agents", "action_mask"], generator)
            _, td = env.step_and_maybe_reset(td)

    run(130)  # warm-up, the compile, and a reset of every environment (episodes are 120 steps)
    _check_called(timings, env.compiled)
    timings.seconds.clear()
    run(args.steps)
    step_total = timings.seconds[("UAMEnv._step",)]
    lines = [
        f"UAMEnv profile: num_envs={args.num_envs}, {args.steps} steps, {'compiled' if env.compiled else 'eager'}"
        f" step, torch {torch.__version__}, {torch.get_num_threads()} threads",
        "",
        f"{'phase (wall clock)':40s} {'ms/step':>9s} {'share of _step':>15s}",
    ]
    for path, total in timings.seconds.items():
        label = "  " * (len(path) - 1) + path[-1]
        lines.append(f"{label:40s} {total / args.steps * 1e3:9.2f} {total / step_total:14.0%}")
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        run(args.steps)
    events = prof.key_averages()
    lines += [
        "",
        "(each row includes the rows indented under it; resets run outside _step)",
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

"""python -m uam_torchrl.oracle [env and eval overrides] out=<dir> [plan=true|false] [time_limit_s=20]
[plan_stops=false|true] [threads=1] [first=K]: writes <dir>/oracle.json (see uam_torchrl.oracle);
first=K solves the evaluation's first K episodes only; bound=reachability (with plan=false) counts the passengers an
unlimited fleet could deliver in time, where the LP is too large."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

OWN = {
    "out": None,
    "plan": "true",
    "time_limit_s": "20",
    "plan_stops": "false",
    "threads": "1",
    "first": None,
    "bound": "lp",
}
USAGE = (
    "usage: python -m uam_torchrl.oracle [env=... env.*=... eval.seed=... eval.episodes=... eval.num_envs=...] "
    "out=<dir> [plan=true|false] [time_limit_s=20] [plan_stops=false|true] [threads=1] [first=K] "
    "[bound=lp|reachability]"
)


def _flag(name: str, value: str) -> bool:
    if value.lower() not in ("true", "false"):
        raise ValueError(f"{name} = {value!r} is not allowed; expected true or false")
    return value.lower() == "true"


def _number(name: str, value: str, kind=float, low: float = 0.0):
    try:
        number = kind(value)
    except ValueError:
        number = None
    if number is None or number <= low:
        raise ValueError(f"{name} = {value!r} is not allowed; expected a number > {low:g}")
    return number


def parse(argv: list[str]) -> tuple[dict, list[str]]:
    own, overrides = dict(OWN), []
    for arg in argv:
        key = arg.split("=", 1)[0]
        if key in OWN and "=" in arg:
            own[key] = arg.split("=", 1)[1]
        else:
            overrides.append(arg)
    if not own["out"]:
        raise ValueError("out=<dir> is missing; oracle.json goes there")
    options = {
        "out": Path(own["out"]),
        "plan": _flag("plan", own["plan"]),
        "plan_stops": _flag("plan_stops", own["plan_stops"]),
        "time_limit_s": _number("time_limit_s", own["time_limit_s"]),
        "threads": _number("threads", own["threads"], int),
        "first": None if own["first"] is None else _number("first", own["first"], int),
        "bound": own["bound"],
    }
    from uam_torchrl.oracle.episodes import check_bound_model

    check_bound_model(options["bound"], options["plan"])
    return options, overrides


def main(argv: list[str]) -> None:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from uam_torchrl.cli import compose_config, composed_run
    from uam_torchrl.env import UAMEnv
    from uam_torchrl.env.config import keys_as_typed
    from uam_torchrl.errors import refuse
    from uam_torchrl.oracle.episodes import ORACLE_JSON, oracle_record, replay_plans, solve_episodes, write_oracle

    if any(arg in ("-h", "--help") for arg in argv):
        print(USAGE)
        return
    try:
        options, overrides = parse(argv)
        if (options["out"] / ORACLE_JSON).exists():
            raise FileExistsError(
                f"{options['out'] / ORACLE_JSON} exists already; choose another out=<dir> (results are never "
                "overwritten)"
            )
        run = composed_run(compose_config(overrides))
        with keys_as_typed("env"):
            UAMEnv(run.env, num_envs=1)  # the env's own checks, in the command line's words
    except (OSError, ValueError, HydraException, OmegaConfBaseException) as error:
        refuse("python -m uam_torchrl.oracle", error)
    started = time.perf_counter()

    def progress(result) -> None:
        plan = "" if result.plan_model is None else f", plan model {result.plan_model:.1f} ({result.plan_status})"
        print(f"episode {result.episode}: {result.arrivals} arrivals, bound {result.upper_bound:.2f}{plan}", flush=True)

    results = solve_episodes(
        run.env,
        run.eval,
        plan=options["plan"],
        time_limit_s=options["time_limit_s"],
        plan_stops=options["plan_stops"],
        threads=options["threads"],
        first=options["first"],
        bound_model=options["bound"],
        progress=progress,
    )
    plan_services = replay_plans(run.env, run.eval, results) if options["plan"] else None
    command = "python -m uam_torchrl.oracle " + " ".join(argv)
    record = oracle_record(run.env, run.eval, results, plan_services, command=command, bound_model=options["bound"])
    record["summary"]["wall_seconds"] = time.perf_counter() - started
    path = write_oracle(options["out"], record)
    print(json.dumps(record["summary"], indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main(sys.argv[1:])

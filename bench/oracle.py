"""How long the perfect-information bound and plan take (uam_torchrl.oracle), against issue #46's
targets: the paper's 100 evaluation episodes, bound and plan, within 30 minutes on 2 cores; at 100
aircraft on dfw_metro the bound of 20 episodes within 60 minutes.

Each setting runs ``python -m uam_torchrl.oracle`` as a user does, timed, into its ``--out``
directory; a setting whose oracle.json exists already is not run again: its own recorded times
(``summary``: wall, bound and plan seconds, which the command measures) are reported instead, and
the report says so. The size of episode 0's model is measured here.

    python bench/oracle.py [--settings paper scale] [--out bench/results/oracle]
    python bench/oracle.py --one-lp scale [--time-limit-s 1800]    # episode 0's LP alone
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from _report import report_header, write_report

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
SETTINGS = {
    # name: (overrides, out directory, target minutes, what the target covers)
    "paper": ([], "docs/paper", 30.0, "100 episodes, the LP bound and the plan"),
    "operations": (["env=operations", "plan=false"], "docs/operations", None, "100 episodes, the LP bound"),
    # +experiment=scale's evaluation: 20 episodes at once (conf/experiment/scale.yaml). Its LP (1.7 M
    # columns) takes longer than the target for one episode (--one-lp scale): the reachability bound.
    "scale": (
        [
            "env.map_file=dfw_metro",
            "env.num_agents=100",
            "eval.episodes=20",
            "eval.num_envs=20",
            "plan=false",
            "bound=reachability",
        ],
        "bench/results/oracle_scale",
        60.0,
        "20 episodes, the reachability bound",
    ),
}


def episode_zero(overrides: list[str]):
    """Episode 0's bound model of a setting, and the seconds to build it."""
    from uam_torchrl.cli import compose_config, composed_run
    from uam_torchrl.env import UAMEnv
    from uam_torchrl.episodes import evaluation_passengers
    from uam_torchrl.oracle import build_network, instance_of

    run = composed_run(compose_config([o for o in overrides if o.startswith(("env", "eval"))]))
    episode = evaluation_passengers(run.env, run.eval)[0]
    env = UAMEnv(run.env)
    started = time.perf_counter()
    network = build_network(
        instance_of(env, episode.start_pads, episode.origin, episode.destination, episode.arrival_step,
                    episode.deadline_step)
    )  # fmt: skip
    return network, time.perf_counter() - started


def model_size(overrides: list[str]) -> dict:
    """Columns, rows and nonzeros of episode 0's bound model, and the seconds to build it."""
    network, built_s = episode_zero(overrides)
    nonzeros = sum(len(rows) for rows in network.builder.entries_row)
    return {"columns": network.builder.size, "rows": network.builder.num_rows, "nonzeros": nonzeros, "build_s": built_s}


def one_lp(name: str, time_limit_s: float) -> dict:
    """Episode 0's bound LP of a setting alone, with a time limit: what one episode costs."""
    from uam_torchrl.oracle import solve_bound

    network, built_s = episode_zero(SETTINGS[name][0])
    solution = solve_bound(network, time_limit_s=time_limit_s)
    return {
        "setting": name,
        "columns": network.builder.size,
        "rows": network.builder.num_rows,
        "build_s": built_s,
        "time_limit_s": time_limit_s,
        "status": solution.status,
        "upper_bound": solution.objective,
        "lp_s": solution.seconds,
    }


def run_setting(name: str, timeout_s: float) -> dict:
    overrides, out, target_min, covers = SETTINGS[name]
    record_path = ROOT / out / "oracle.json"
    reused = record_path.exists()
    started = time.perf_counter()
    status = "reused"
    if not reused:
        command = [sys.executable, "-m", "uam_torchrl.oracle", *overrides, f"out={out}"]
        try:
            done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
            status = "finished" if done.returncode == 0 else f"failed (exit {done.returncode}): {done.stderr[-500:]}"
        except subprocess.TimeoutExpired:
            status = f"stopped after {timeout_s:.0f} s"
    wall_s = time.perf_counter() - started
    row = {"setting": name, "overrides": overrides, "covers": covers, "target_min": target_min, "status": status}
    row.update(model_size(overrides))
    if record_path.exists():
        summary = json.loads(record_path.read_text())["summary"]
        row.update(
            episodes=summary["episodes_solved"],
            wall_min=summary["wall_seconds"] / 60,
            bound_s_per_episode=summary["bound_seconds_total"] / summary["episodes_solved"],
            plan_s_per_episode=summary.get("plan_seconds_total", 0.0) / summary["episodes_solved"],
            source=str(record_path.relative_to(ROOT)),
        )
        row["holds"] = None if target_min is None else row["wall_min"] <= target_min
    else:
        row.update(episodes=0, wall_min=wall_s / 60, holds=False)
    one_lp_file = RESULTS / f"oracle_{name}_lp.json"
    if one_lp_file.exists():  # what the LP of episode 0 alone took (--one-lp)
        row["one_lp"] = {k: json.loads(one_lp_file.read_text())[k] for k in ("status", "lp_s", "time_limit_s")}
    return row


def table(rows: list[dict], header: dict) -> str:
    lines = [
        "# The perfect-information bound and plan: how long they take",
        "",
        f"`python bench/oracle.py` on {header['cpu']}, {header['date']} (HiGHS, 1 thread per solve). "
        "Times are the command's own (oracle.json's summary); a reused file was measured when it was made.",
        "",
        "| setting | covers | model (episode 0) | episodes | wall min | bound s/episode | plan s/episode | target | "
        "holds | status |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        model = f"{r['columns']:,} columns, {r['rows']:,} rows"
        target = "–" if r["target_min"] is None else f"{r['target_min']:.0f} min"
        holds = "–" if r["holds"] is None else ("yes" if r["holds"] else "**no**")
        bound = f"{r['bound_s_per_episode']:.1f}" if "bound_s_per_episode" in r else "–"
        plan = f"{r['plan_s_per_episode']:.1f}" if "plan_s_per_episode" in r else "–"
        lines.append(
            f"| {r['setting']} | {r['covers']} | {model} | {r['episodes']} | {r['wall_min']:.1f} | {bound} | {plan} | "
            f"{target} | {holds} | {r['status']} |"
        )
    for r in rows:
        if "one_lp" in r:
            lp = r["one_lp"]
            lines.append(
                f"\n{r['setting']}: episode 0's LP alone (`python bench/oracle.py --one-lp {r['setting']}`, "
                f"`bench/results/oracle_{r['setting']}_lp.md`): {lp['status']} after {lp['lp_s']:.0f} s "
                f"(limit {lp['time_limit_s']:.0f} s)."
            )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--settings", nargs="+", default=["paper", "scale"], choices=sorted(SETTINGS))
    parser.add_argument("--timeout-min", type=float, default=90.0, help="stop a setting's command after this")
    parser.add_argument("--out", default=str(RESULTS / "oracle"))
    parser.add_argument("--one-lp", choices=sorted(SETTINGS), help="only episode 0's bound LP of this setting")
    parser.add_argument("--time-limit-s", type=float, default=1800.0, help="HiGHS's limit for --one-lp")
    args = parser.parse_args()
    header = report_header("oracle", threads=1)
    if args.one_lp:
        row = one_lp(args.one_lp, args.time_limit_s)
        text = (
            f"# Episode 0's bound LP, {args.one_lp}\n\n`python bench/oracle.py --one-lp {args.one_lp} --time-limit-s "
            f"{args.time_limit_s:.0f}` on {header['cpu']}, {header['date']}: {row['columns']:,} columns, "
            f"{row['rows']:,} rows, built in {row['build_s']:.1f} s; HiGHS (interior point, 1 thread): "
            f"{row['status']} after {row['lp_s']:.0f} s, objective {row['upper_bound']:.2f}.\n"
        )
        write_report(RESULTS / f"oracle_{args.one_lp}_lp", {**header, **row}, text)
        return
    rows = [run_setting(name, args.timeout_min * 60) for name in args.settings]
    write_report(args.out, {**header, "settings": rows}, table(rows, header))


if __name__ == "__main__":
    main()

"""A sweep's evaluations in marl-eval's raw-data layout (instadeepai/marl-eval, after Gorsane et al.
2022), so they go to marl-eval or rliable unchanged:

    {environment: {task: {algorithm: {run: {"step_0": {"step_count": n, metric: [per episode]},
                                            "absolute_metrics": {metric: [per episode]}}}}}}

environment is ``uam_torchrl``; a task is the map and the observability (``dallas_pomdp``); an
algorithm is the report's setting label; a run is a seed (``seed_3``). A run is evaluated once,
after training, so it has one step, whose ``step_count`` is the environment steps it trained on
(0 for a fixed policy), and its ``absolute_metrics`` are that evaluation's episodes. Metrics, one
value per evaluation episode: ``return`` (the episode's reward, mean over agents), ``services``
(passengers delivered, all agents) and ``share_of_demand_served``.
"""

from __future__ import annotations

import json
from pathlib import Path

from uam_torchrl.report.runs import Run, Setting

MARL_EVAL_JSON = "marl_eval.json"
ENVIRONMENT = "uam_torchrl"


def task_name(run: Run) -> str:
    map_file = str((run.config.get("env") or {}).get("map_file", "dallas"))
    return f"{Path(map_file).stem}_{run.obs}"


def episode_metrics(run: Run) -> dict[str, list[float]]:
    """Per evaluation episode: the values marl-eval aggregates (eval_episodes.csv holds them per agent)."""
    episodes = run.episodes  # (E, J) arrays; per-episode values repeated over the agents
    return {
        "return": episodes["reward"].mean(-1).tolist(),
        "services": episodes["services"].sum(-1).tolist(),
        "share_of_demand_served": episodes["share_of_demand_served"][:, 0].tolist(),
    }


def marl_eval_data(settings: dict[tuple[str, str], Setting]) -> dict:
    data: dict = {}
    for (label, _obs), setting in sorted(settings.items()):
        for run in setting.runs:
            metrics = episode_metrics(run)
            frames = run.train_log.get("env_frames")
            step_count = int(frames[-1]) if frames is not None and len(frames) else 0
            runs = data.setdefault(ENVIRONMENT, {}).setdefault(task_name(run), {}).setdefault(label, {})
            runs[f"seed_{run.seed}"] = {"step_0": {"step_count": step_count, **metrics}, "absolute_metrics": metrics}
    return data


def write_marl_eval(settings: dict[tuple[str, str], Setting], out_dir: Path) -> Path:
    path = Path(out_dir) / MARL_EVAL_JSON
    path.write_text(json.dumps(marl_eval_data(settings), indent=1) + "\n")
    return path

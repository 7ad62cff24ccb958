"""What exact aircraft distances cost the step, against cdist's matrix-product form, alternated in
one process (the exact form is the simulator's since #26: the matrix product, which torch takes from
J > 25, erred by up to 64 m at the map's coordinates and differed between CPUs).

    python bench/distance_cost.py      # -> bench/results/distance_cost.json
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

import uam_torchrl.env.uam_env as uam_env
from uam_torchrl.env import EnvConfig, UAMEnv
from uam_torchrl.env.actions import random_valid_action

OUT = Path(__file__).resolve().parent / "results" / "distance_cost.json"
FORMS = {"exact": "donot_use_mm_for_euclid_dist", "matrix_product": "use_mm_for_euclid_dist_if_necessary"}
POINTS = ((10, 256), (100, 64), (1000, 4))  # (aircraft, environments) on the 28-site metro map


def step_ms(env: UAMEnv, td, generator, steps: int = 20) -> tuple[float, object]:
    start = time.perf_counter()
    for _ in range(steps):
        td.set(env.action_key, random_valid_action(td.get(("agents", "action_mask")), generator))
        _, td = env.step_and_maybe_reset(td)
    return (time.perf_counter() - start) / steps * 1e3, td


def main() -> None:
    rows = []
    for agents, envs in POINTS:
        config = EnvConfig(
            map_file="dfw_metro", num_agents=agents, initial_pads="round_robin", compile=False,
            observation={"nearest_aircraft": 8},
        )  # fmt: skip
        env = UAMEnv(config, num_envs=envs, seed=0)
        generator, td = torch.Generator().manual_seed(0), env.reset()
        best = {name: float("inf") for name in FORMS}
        for _ in range(6):  # alternate, keep each form's best
            for name, mode in FORMS.items():
                uam_env.EXACT_CDIST = mode
                ms, td = step_ms(env, td, generator)
                best[name] = min(best[name], ms)
        uam_env.EXACT_CDIST = FORMS["exact"]
        rows.append({"agents": agents, "envs": envs, **{f"{k}_ms_per_step": v for k, v in best.items()}})
        ratio = best["exact"] / best["matrix_product"]
        print(f"J = {agents:4d}, {envs:3d} envs: exact {best['exact']:.2f} ms/step, matrix product "
              f"{best['matrix_product']:.2f} ms/step, ratio {ratio:.2f}")  # fmt: skip
    OUT.write_text(json.dumps({"threads": torch.get_num_threads(), "points": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()

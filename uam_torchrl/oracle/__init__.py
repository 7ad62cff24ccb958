"""How far from the best possible: a perfect-information bound and plan for every evaluation episode.

    python -m uam_torchrl.oracle [env and eval overrides, as run.py takes them] out=<dir>
        [plan=true|false] [time_limit_s=20] [first=K] [bound=lp|reachability]

For each episode of the evaluation (the same ``eval.seed``, ``eval.episodes`` and ``eval.num_envs``
give the same passengers to every policy: uam_torchrl.episodes), ``<dir>/oracle.json`` holds
``upper_bound``, the most passengers any policy could deliver knowing every arrival in advance (the LP
relaxation of :mod:`uam_torchrl.oracle.model`, whose relaxations :func:`instance.relaxations` lists),
and with ``plan=true`` (the default) ``plan_services``: what an integer solution of the same model,
flown in the simulator under its own rules, delivers (:mod:`uam_torchrl.oracle.plan`). The plan knows
the future, so it is a lower bound on the perfect-information optimum, never a like-for-like rule.
"""

from uam_torchrl.oracle.instance import Instance, instance_of, relaxations
from uam_torchrl.oracle.model import build_network, solve_bound, solve_plan

__all__ = ["Instance", "build_network", "instance_of", "relaxations", "solve_bound", "solve_plan"]

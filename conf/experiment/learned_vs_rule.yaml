# @package _global_
# Issue #28 item 5 (beyond the paper): learned dispatchers started from the like-for-like rule
# (greedy_local: no more information than an actor) against that rule, greedy (every queue, from the
# global state) and Monte Carlo, at the paper's size, POMDP, 10 seeds in two groups trained
# together. Twice the paper's 5 500 training episodes: after imitation the training services still
# rose at the end of the paper's budget in every seed (docs/experiments/2026-12-18-learned-vs-rule.md).
#   python run.py -m +experiment=learned_vs_rule hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
#   python -m uam_torchrl.report multirun/learned_vs_rule/<date>
train:
  episodes: 11000
hydra:
  sweeper:
    params:
      seeds: "[0,1,2,3,4],[5,6,7,8,9]"
      algo: commnet_mappo_imitation,commnet_mappo_imitation_queues,commnet_ctde_imitation,commnet_ctde_kickstart,greedy_local,greedy,monte_carlo
      obs: pomdp
  sweep:
    dir: multirun/learned_vs_rule/${now:%Y-%m-%d_%H-%M-%S-%f}

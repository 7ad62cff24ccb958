# @package _global_
# The paper's method at scale (issue #10): commnet_ctde (TD actor-critic, centralized critic) on
# +experiment=scale's map, fleet and budget, with the levers that make its argmax serve there, each
# measured one at a time (docs/experiments/2026-12-17-scale-commnet-ctde.md): 10 gradient steps per finished
# episode (J = 100 would take about 175 min), δ standardised over each mini-batch, an entropy bonus
# of 0.01 and PPO's actor learning rate 3e-4; and it evaluates the checkpoint (every 25 iterations)
# that serves most on 20 validation episodes of their own seed (train.keep_best_by=validation), not
# the one that ends the best window of training services. 5 seeds: 70.05, 61.20, 59.60, 59.25
# services per episode (5.94x, 5.19x, 5.06x, 5.03x Monte Carlo) in seeds 2, 3, 1, 4, and 58.85
# (4.99x) in seed 0; by the training window 3 of 5 (seeds 0 and 3: 36.55, 33.75).
# Monte Carlo and greedy come from +experiment=scale (their trainer ignores these keys, PPO has not
# all of them, so this sweep runs commnet_ctde alone):
#   python run.py -m +experiment=scale_ctde hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
#   python docs/experiments/scripts/scale_learning.py multirun/scale-ctde --best-window 25 --validation-seed 1 \
#       --baselines <the scale sweep>
defaults:
  - scale
  - _self_

train:
  keep_best_by: validation
trainer:
  updates_per_episode: 10
  normalize_advantage: true
  entropy_coeff: 0.01
  lr_actor: 3.0e-4
hydra:
  sweeper:
    params:
      algo: commnet_ctde
      seed: 0,1,2,3,4
  sweep:
    dir: multirun/scale-ctde/${now:%Y-%m-%d_%H-%M-%S-%f}

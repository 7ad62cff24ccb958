# @package _global_
# The paper's method at scale (issue #10): commnet_ctde (TD actor-critic, centralized critic) on
# +experiment=scale's map, fleet and budget, with the levers that make its argmax serve there, each
# measured one at a time (docs/results.md, "Learning at scale"): 10 gradient steps per finished
# episode (J = 100 would take about 175 min), δ standardised over each mini-batch, an entropy bonus
# of 0.01 and PPO's actor learning rate 3e-4. 5 seeds: 70.05, 60.00, 59.25 services per episode
# (5.94x, 5.09x, 5.03x Monte Carlo) in seeds 2, 1, 4, and 36.55, 33.75 (3.10x, 2.86x) in seeds 0, 3.
# Monte Carlo and greedy come from +experiment=scale (their trainer ignores these keys, PPO has not
# all of them, so this sweep runs commnet_ctde alone):
#   python run.py -m +experiment=scale_ctde hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
#   python bench/scale_learning.py multirun/scale-ctde --best-window 25 --baselines <the scale sweep>
defaults:
  - scale
  - _self_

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

# @package _global_
# Beyond the paper: the rule-based dispatcher (an upper reference) and CommNet + centralized critic
# trained with PPO in the setting that learns here (docs/results.md), against Monte Carlo, all
# under potential-based reward shaping. The label keeps these rows apart from the paper-setting ones.
#   python run.py -m +experiment=paper_extended [hydra/launcher=joblib]
label: ${algo.name} (potential)
env:
  reward:
    shaping: potential
algo:
  reward: individual   # ignored by greedy and monte_carlo, which do not learn
  lr_actor: 0.001
  minibatches: 8
hydra:
  sweeper:
    params:
      algo: greedy,commnet_mappo,monte_carlo
      obs: pomdp,fomdp
      seed: 0,1,2
  sweep:
    dir: multirun/paper_extended/${now:%Y-%m-%d_%H-%M-%S-%f}

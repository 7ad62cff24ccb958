# @package _global_
# The paper's Monte Carlo baseline: uniformly random valid actions, nothing trained.
defaults:
  - /trainer: none
  - /actor: random
  - /critic: none
algo:
  name: monte_carlo

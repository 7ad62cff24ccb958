# @package _global_
# The rule-based dispatcher (beyond the paper): fly passengers home, fetch waiting ones, charge when low.
defaults:
  - /trainer: none
  - /actor: greedy
  - /critic: none
algo:
  name: greedy

# @package _global_
# IAC: CommNet actors + one independent critic per agent on its own reward, with commnet_ctde's
# learner, so the comparison is of critics (and rewards) only.
defaults:
  - /trainer: td_ac
  - /actor: commnet
  - /critic: independent
algo:
  name: iac
trainer:
  reward: individual

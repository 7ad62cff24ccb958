# @package _global_
# The proposed method read literally (paper Sec. IV, Algorithm 1, Table IV): the reward's state
# terms paid every step, the TD actor-critic step on replayed transitions without correction, actor
# lr 1e-2. It collapses (docs/experiments/2026-12-16-stabilizers.md); `algo=commnet_ctde` is the stabilised preset.
#   python run.py algo=commnet_ctde_literal obs=pomdp seed=<k>
defaults:
  - /trainer: td_ac
  - /actor: commnet
  - /critic: centralized
algo:
  name: commnet_ctde
label: commnet_ctde (literal)
env:
  reward:
    shaping: paper
trainer:
  lr_actor: 0.01
  importance_weight_clip: null

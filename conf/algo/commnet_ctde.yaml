# @package _global_
# The proposed method: CommNet actors + one centralized critic V(s), trained by the TD actor-critic
# with Algorithm 1's schedule and the fewest stabilisers that make it learn (the td_ac trainer's
# defaults: docs/experiments/2026-12-16-stabilizers.md). The paper read literally: algo=commnet_ctde_literal.
defaults:
  - /trainer: td_ac
  - /actor: commnet
  - /critic: centralized
algo:
  name: commnet_ctde

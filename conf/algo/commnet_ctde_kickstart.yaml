# @package _global_
# The paper's architecture and learner (commnet_ctde: CommNet actors, centralized critic, the TD
# actor-critic of Algorithm 1) started from the like-for-like rule and kept near it while it learns
# (issue #28, beyond the paper): behaviour cloning of greedy_local's actions, then the TD updates
# with the rule's cross-entropy in the actor's loss, its weight falling from 1 to 0 over the first
# 86 iterations (kickstarting, Schmitt et al. 2018), and the checkpoint that ends the best
# 20-iteration window of training services evaluated (train.keep_best). Without the kickstart
# (algo=commnet_ctde_imitation) the TD learner forgets the rule within 16 iterations; with it, it
# holds the rule's level while the weight is above ~0.1 and forgets after
# (docs/experiments/2026-12-18-learned-vs-rule.md, "Kickstarting the TD learner").
#   python run.py algo=commnet_ctde_kickstart obs=pomdp seed=<k>
defaults:
  - /trainer: td_ac
  - /actor: commnet
  - /critic: centralized
algo:
  name: commnet_ctde
label: commnet_ctde (imitation + kickstart)
train:
  imitate: greedy_local
  imitation:
    kickstart: 1.0
    kickstart_iterations: 86
  keep_best: 20

# @package _global_
# The rule-prior learner at scale (issue #28, beyond the paper): +experiment=scale's map, fleet and
# budget, with commnet_mappo's actor starting from greedy_local and learning corrections to it
# (actor.prior, β = 4: the most likely action is the rule's at the start), and the three levers
# that stopped PPO from lowering its own reward at 100 aircraft, each measured one at a time on
# seed 0 (docs/experiments/2026-12-18-scale-prior.md):
# - no entropy bonus (0.03 raised the entropy from 0.37 to 0.94 in 15 iterations, undoing the prior);
# - the reward without the first-visit bonus, and its shaping discounted with the learner's γ
#   (Ng et al.'s form; with 1.0 the discounted return pays to stay on the ground, and β = 2 stopped
#   landing within 26 iterations);
# - one V(o_j) critic for all agents, hidden 64 (the team's V(s) explained 0.11-0.18 of the
#   agents' individual returns, V(o_j) 0.86-0.93).
# 150 iterations of 16 episodes (the scale preset's 300 halved): in seeds 0 and 1 the most likely
# action served no more after iteration 150 than before it (seed 0: 197.90 at 150, 198.00 at 275;
# seed 1: 200.05 at 150, 199.85 at 300, against greedy_local's 201.35 on the same 20 episodes),
# and the half budget lets 10 seeds run in one sitting (about 20 min a pair side by side).
# Seeds 0-9 (2026-12-18, 19.6-25.0 min of training each, two side by side): 199.07 [197.70, 199.83]
# per evaluation episode, 98.9 % of greedy_local, no seed above it (docs/scale_prior/results.md).
# The baselines come from +experiment=scale.
#   python run.py -m +experiment=scale_prior hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
defaults:
  - scale
  - override /algo: commnet_mappo  # also without -m: the label below is this learner's
  - override /critic: independent
  - _self_

label: commnet_mappo (rule prior)
actor:
  prior: greedy_local
  prior_logit: 4.0
critic:
  share_params: true
  hidden: 64
trainer:
  entropy_coeff: 0.0
train:
  episodes: 2400
env:
  reward:
    vertiport_visit: 0.0
    shaping_gamma: ${trainer.gamma}
hydra:
  sweeper:
    params:
      algo: commnet_mappo
      seed: 0,1,2,3,4,5,6,7,8,9
  sweep:
    dir: multirun/scale-prior/${now:%Y-%m-%d_%H-%M-%S-%f}

# @package _global_
# The proposed method read literally (paper Sec. IV, Algorithm 1, Table IV): the reward's state
# terms paid every step, the TD actor-critic step on replayed transitions without correction, actor
# lr 1e-2. It collapses (docs/results.md); `algo=commnet_ctde` is the stabilised preset.
#   python run.py algo=commnet_ctde_literal obs=pomdp seed=<k>
label: commnet_ctde (literal)
env:
  reward:
    shaping: paper
algo:
  name: commnet_ctde
  actor: commnet
  critic: centralized
  reward: team
  gamma: 0.98
  lr_actor: 0.01
  lr_critic: 0.0025
  hidden: 64
  critic_hidden: 256
  comm_steps: 2
  replay: true
  replay_size: 50000
  replay_batch_size: 32
  updates_per_episode: ${env.num_agents}

# @package _global_
# Independent DQN (Table IV): per-agent Q-networks (the MLP actor, parameters not shared), ε-greedy
# over valid actions, replay and a target network.
defaults:
  - /trainer: dqn
  - /actor: mlp
  - /critic: none
algo:
  name: dqn
actor:
  share_params: false

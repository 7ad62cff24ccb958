# Independent DQN: per-agent Q-networks, ε-greedy over valid actions, replay and a target network (Table IV)
name: dqn
actor: q_network
critic: none
reward: individual
lr_actor: 0.001
replay_size: 50000
replay_batch_size: 32
updates_per_batch: 100
epsilon_init: 0.275
epsilon_end: 0.01
epsilon_decay: 5.0e-05

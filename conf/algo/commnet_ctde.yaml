# CommNet actors + one centralized critic V(s), TD actor-critic (the proposed method)
name: commnet_ctde
actor: commnet
critic: centralized
reward: team
# Table IV: lr actor 1e-2, lr critic 2.5e-3, gamma 0.98, hidden 64 (actor) / 256 (critic), ReLU, Adam.
gamma: 0.98
lr_actor: 0.01
lr_critic: 0.0025
hidden: 64
critic_hidden: 256
comm_steps: 2
# Algorithm 1's schedule: a replay of 5e4 transitions; after each finished episode, J updates on
# mini-batches of |B| = 32 (64 parallel episodes: 640 per iteration, 55 000 over the budget).
replay: true
replay_size: 50000
replay_batch_size: 32
updates_per_episode: ${env.num_agents}

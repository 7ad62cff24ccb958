# half CommNet, half MLP actors + one centralized critic
name: hybrid
actor: hybrid
critic: centralized
reward: team
# The same learner as the commnet_ctde preset, so the comparison is of actors and critics only.
lr_actor: 0.0001
importance_weight_clip: 1.0
# Algorithm 1's schedule: a replay of 5e4 transitions; after each finished episode, J updates on
# mini-batches of |B| = 32 (64 parallel episodes: 640 per iteration, 55 000 over the budget).
replay: true
replay_size: 50000
replay_batch_size: 32
updates_per_episode: ${env.num_agents}

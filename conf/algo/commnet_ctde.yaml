# CommNet actors + one centralized critic V(s), TD actor-critic (the proposed method) with Algorithm
# 1's schedule and the fewest stabilisers that make it learn (docs/results.md, bench/stabilizers.py):
# truncated importance weights on the replayed actor step and an actor learning rate of 1e-4 (the
# environment's default reward is potential-shaped). The paper read literally: algo=commnet_ctde_literal.
name: commnet_ctde
actor: commnet
critic: centralized
reward: team
# Table IV: lr critic 2.5e-3, gamma 0.98, hidden 64 (actor) / 256 (critic), ReLU, Adam.
gamma: 0.98
lr_actor: 0.0001             # Table IV: 1e-2, which collapses the policy within one iteration here
lr_critic: 0.0025
hidden: 64
critic_hidden: 256
comm_steps: 2
importance_weight_clip: 1.0  # min(1, π/μ) on δ·∇log π of a replayed action
# Algorithm 1's schedule: a replay of 5e4 transitions; after each finished episode, J updates on
# mini-batches of |B| = 32 (64 parallel episodes: 640 per iteration, 55 000 over the budget).
replay: true
replay_size: 50000
replay_batch_size: 32
updates_per_episode: ${env.num_agents}

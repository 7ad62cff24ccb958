# Half CommNet, half MLP actors (the Hybrid baseline's) + one centralized critic, trained with PPO (beyond the paper)
# The commnet_mappo learner and hyper-parameters; only the actor differs.
name: hybrid_mappo
actor: hybrid
critic: centralized
reward: team
lr_actor: 0.0003
lr_critic: 0.001
entropy_coeff: 0.01
clip_epsilon: 0.2
gae_lambda: 0.95
ppo_epochs: 4
minibatches: 4

# CommNet actors + centralized critic trained with PPO and GAE (beyond the paper)
name: commnet_mappo
actor: commnet
critic: centralized
reward: team
lr_actor: 0.0003
lr_critic: 0.001
entropy_coeff: 0.01
clip_epsilon: 0.2
gae_lambda: 0.95
ppo_epochs: 4
minibatches: 4

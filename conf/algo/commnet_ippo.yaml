# CommNet actors + one independent critic per agent on its own reward (IAC's), trained with PPO (beyond the paper)
# The commnet_mappo learner and hyper-parameters; only the critic and the reward differ.
name: commnet_ippo
actor: commnet
critic: independent
reward: individual
lr_actor: 0.0003
lr_critic: 0.001
entropy_coeff: 0.01
clip_epsilon: 0.2
gae_lambda: 0.95
ppo_epochs: 4
minibatches: 4

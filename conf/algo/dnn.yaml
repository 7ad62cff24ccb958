# MLP actors of CommNet's depth, no communication + one centralized critic
name: dnn
actor: mlp
critic: centralized
reward: team
minibatches: 1      # one TD actor-critic step per collected batch

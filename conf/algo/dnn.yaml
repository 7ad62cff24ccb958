# MLP actors of CommNet's depth, no communication + one centralized critic
name: dnn
actor: mlp
critic: centralized
reward: team

# half CommNet, half MLP actors + one centralized critic
name: hybrid
actor: hybrid
critic: centralized
reward: team
minibatches: 1      # one TD actor-critic step per collected batch

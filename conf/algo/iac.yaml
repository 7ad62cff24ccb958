# CommNet actors + one independent critic per agent on its own reward
name: iac
actor: commnet
critic: independent
reward: individual
minibatches: 1      # one TD actor-critic step per collected batch

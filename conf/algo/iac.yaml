# CommNet actors + one independent critic per agent on its own reward
name: iac
actor: commnet
critic: independent
reward: individual

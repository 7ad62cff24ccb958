# uniformly random valid actions, no training
name: monte_carlo
actor: random
critic: none
reward: team

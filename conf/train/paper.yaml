# The paper's budget: 5 500 training episodes (Table IV), 64 collected in parallel per iteration.
episodes: 5500
num_envs: 64
checkpoint_every: 10

# A few seconds: for tests and for trying the pipeline.
episodes: 4
num_envs: 2
checkpoint_every: 1

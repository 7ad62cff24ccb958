# CSV only (always written): train_log.csv in the run directory.
tensorboard: false
wandb: false

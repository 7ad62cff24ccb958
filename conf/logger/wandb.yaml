# CSV + wandb in offline mode: runs under <run dir>/wandb, upload later with `wandb sync <run dir>/wandb/offline-run-*`.
wandb: true
wandb_mode: offline

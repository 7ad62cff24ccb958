# CSV + TensorBoard event files under <run dir>/tensorboard (tensorboard --logdir outputs).
tensorboard: true

# A Slurm cluster through submitit: one job per sweep point.
#   python run.py -m +experiment=paper hydra/launcher=slurm hydra.launcher.partition=<yours>
# Logs and submission files land in the sweep directory's .submitit/.
defaults:
  - submitit_slurm

timeout_min: 60          # one paper run takes 1–3 min on 2 CPU cores; generous for slow nodes
cpus_per_task: 2
gpus_per_node: 0         # set 1 together with device=cuda
mem_gb: 8
nodes: 1
tasks_per_node: 1
partition: null
array_parallelism: 32    # at most this many of the sweep's jobs run at once

# python run.py [group=choice ...] [key=value ...]; the schema is uam_torchrl.config.RunConfig.
defaults:
  - run_schema
  - env: dallas
  - obs: pomdp
  - algo: commnet_ctde
  - train: paper
  - logger: wandb
  - _self_

seed: 0
seeds: null  # seeds=[0,...,9]: the seeds trained together in one process, one run directory each
device: cpu
resume: null
eval:
  episodes: 100
  seed: 2023
  num_envs: 100
  video: true  # eval_episode0.gif beside metrics.json

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}_${algo.name}_${env.obs_mode}_${seeds_name:${seed},${seeds}}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${algo.name}_${env.obs_mode}_${seeds_name:${seed},${seeds}}

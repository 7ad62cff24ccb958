# @package _global_
# The paper's comparisons in POMDP, 5 seeds (docs/results.md): both of its benchmark groups (Table ①:
# commnet_ctde, hybrid, dnn; Table ②: commnet_ctde, iac, dqn; both: monte_carlo) and, beyond the
# paper, the greedy dispatcher and the PPO learner (commnet_mappo). The first of the three sweeps of
# `make paper`; IAC, the slowest job, first so that two workers end together.
#   python run.py -m +experiment=paper hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
hydra:
  sweeper:
    params:
      algo: iac,commnet_ctde,hybrid,dnn,commnet_mappo,dqn,greedy,monte_carlo
      obs: pomdp
      seed: 0,1,2,3,4
  sweep:
    dir: multirun/paper/${now:%Y-%m-%d_%H-%M-%S-%f}

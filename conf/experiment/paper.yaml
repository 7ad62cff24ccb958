# @package _global_
# Both of the paper's benchmark groups in one sweep, each job once (commnet_ctde and monte_carlo
# belong to both): what `make paper` runs. The report splits them back into Tables ① and ②.
#   python run.py -m +experiment=paper hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
hydra:
  sweeper:
    params:
      algo: commnet_ctde,hybrid,dnn,iac,dqn,monte_carlo
      obs: pomdp,fomdp
      seed: 0,1,2
  sweep:
    dir: multirun/paper/${now:%Y-%m-%d_%H-%M-%S-%f}

# @package _global_
# Every paper algorithm and the PPO learner in FOMDP, 3 seeds: the paper's POMDP-vs-FOMDP reward
# claims (Tables ① and ②). Greedy reads the global state in either observability and is left out.
#   python run.py -m +experiment=paper_fomdp hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
hydra:
  sweeper:
    params:
      algo: iac,commnet_ctde,hybrid,dnn,commnet_mappo,dqn,monte_carlo
      obs: fomdp
      seeds: "[0,1,2]"  # trained together, one job per algorithm (docs/training.md)
  sweep:
    dir: multirun/paper_fomdp/${now:%Y-%m-%d_%H-%M-%S-%f}

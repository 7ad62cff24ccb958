# @package _global_
# The paper's architectural claims (CommNet > Hybrid > DNN; centralized > independent critic) with a
# second learner, PPO, so that a collapse of the TD actor-critic cannot decide them: the Hybrid and
# DNN actors and IAC's independent critics under commnet_mappo's learner. POMDP, 3 seeds (commnet_mappo
# itself runs in the `paper` sweep).
#   python run.py -m +experiment=paper_learners hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
hydra:
  sweeper:
    params:
      algo: commnet_ippo,hybrid_mappo,dnn_mappo
      obs: pomdp
      seeds: "[0,1,2]"  # trained together, one job per algorithm (docs/training.md)
  sweep:
    dir: multirun/paper_learners/${now:%Y-%m-%d_%H-%M-%S-%f}

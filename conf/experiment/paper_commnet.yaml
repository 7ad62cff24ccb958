# @package _global_
# The paper's first benchmark group (Sec. V-B1, Table ①): how much communication helps.
#   python run.py -m +experiment=paper_commnet [hydra/launcher=joblib] [seed=0,1,2,3,4]
hydra:
  sweeper:
    params:
      algo: commnet_ctde,hybrid,dnn,monte_carlo
      obs: pomdp,fomdp
      seed: 0,1,2
  sweep:
    dir: multirun/paper_commnet/${now:%Y-%m-%d_%H-%M-%S-%f}

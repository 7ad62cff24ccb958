# @package _global_
# The paper's second benchmark group (Sec. V-B2, Table ②): centralized critic vs independent learners.
#   python run.py -m +experiment=paper_ctde [hydra/launcher=joblib]
hydra:
  sweeper:
    params:
      algo: commnet_ctde,iac,dqn,monte_carlo
      obs: pomdp,fomdp
      seed: 0,1,2
  sweep:
    dir: multirun/paper_ctde/${now:%Y-%m-%d_%H-%M-%S-%f}

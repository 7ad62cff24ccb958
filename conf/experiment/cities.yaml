# @package _global_
# A dispatcher for any city (issue #47, beyond the paper): every setting trained over generated
# cities (env=cities: a city per environment, drawn at each reset from seeds 0-499, 4-10 pads) and
# evaluated on the 20 held-out cities (seeds 1 000 000-1 000 019, 5 episodes each), 10 seeds trained
# together: the imitation-started PPO dispatcher (commnet_mappo_cities), the paper's architecture
# (CommNet with a centralized critic, TD) on the same egocentric observation, and the rules on the
# same episodes.
#   python run.py -m +experiment=cities threads=1
#   python -m uam_torchrl.report multirun/cities/<date> --out docs/cities --compact
defaults:
  - override /env: cities
hydra:
  sweeper:
    params:
      algo: greedy_local,greedy,monte_carlo,commnet_mappo_cities,commnet_ctde
      obs: pomdp
      seeds: "[0,1,2,3,4,5,6,7,8,9]"
  sweep:
    dir: multirun/cities/${now:%Y-%m-%d_%H-%M-%S-%f}

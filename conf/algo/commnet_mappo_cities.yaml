# @package _global_
# A dispatcher for any city (issue #47, beyond the paper): commnet_mappo started from the
# like-for-like rule, trained over generated cities. Behaviour cloning of greedy_local on the
# egocentric observation (DAgger rounds, uam_torchrl/imitation.py), then PPO's updates, each
# environment drawing its own training city at every reset (what env=cities sets; the preset turns
# it on itself, so that it is never trained on one map); evaluated on the held-out cities. The
# centralized critic reads the global state, which then says where each city's pads lie.
#   python run.py algo=commnet_mappo_cities seed=<k>
defaults:
  - /trainer: ppo
  - /actor: commnet
  - /critic: centralized
algo:
  name: commnet_mappo
label: commnet_mappo (cities, imitation)
train:
  imitate: greedy_local
env:
  observation:
    frame: egocentric
    nearest_aircraft: 4
    nearest_vertiports: 8
  cities:
    enabled: true

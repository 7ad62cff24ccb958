# Each environment its own generated city (beyond the paper; issue #47, docs/environment.md §2):
# `python run.py env=cities ...` trains on cities drawn at every reset from seeds 0-499 of the map
# generator (4-10 pads, 10-30 arrivals per pad and hour, in the Dallas area: Dallas has 5 pads and
# 20 per pad); evaluation flies the 20 held-out cities of seeds 1 000 000-1 000 019 in turn. The
# observation is the egocentric one (§6): the map layout names pads by index. Every other rule is
# the calibrated simulator's.
defaults:
  - dallas
  - _self_

observation:
  frame: egocentric
  nearest_aircraft: 4
  nearest_vertiports: 8     # every pad of most cities; the farthest two of a 10-pad one are not listed
cities:
  enabled: true
  train_seeds: [0, 500]
  eval_seeds: [1000000, 1000020]
  vertiports: [4, 10]
  mean_arrivals_per_h: [10.0, 30.0]
  half_width_m: 32000.0
  split: train

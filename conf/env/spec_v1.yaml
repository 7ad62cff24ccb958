# The simulator's first rules (SPEC's readings before the Monte Carlo calibration of
# docs/environment.md §12), to rerun earlier results: `python run.py env=spec_v1 ...`.
# Aircraft are lost at 0 kWh airborne, hover is allowed, a flight may land where it took off, a
# descent snaps to a pad within 1.6 km, and the reward pays its state terms every step.
defaults:
  - dallas
  - _self_

landing_radius_m: 1600.0
depletion: lost
airborne_hold: true
land_at_departure: true
reward:
  shaping: paper

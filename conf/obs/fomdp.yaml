# @package env
# Full observability: every distance is given.
obs_mode: fomdp

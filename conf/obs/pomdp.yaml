# @package env
# Partial observability (paper default): distances beyond D_th read -1.
obs_mode: pomdp

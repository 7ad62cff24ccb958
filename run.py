"""Train and evaluate one configuration:

    python run.py algo=commnet_ctde obs=pomdp            # the paper's proposed setting
    python run.py algo=dnn obs=fomdp train=smoke seed=1  # any group choice, any key override
    python run.py -m algo=commnet_ctde,dnn seed=0,1,2    # a Hydra multirun sweep
    python run.py resume=outputs/<date>/<run>            # continue a killed run where it stopped

Outputs (in the Hydra run directory): metrics.json, eval_episodes.csv, train_log.csv,
checkpoints/, and the logger backends' files. A single run is composed once and checked before
anything is created (uam_torchrl/cli.py): a refusal is one line on stderr and exit code 2; a run
that fails while running exits 1 with its traceback in error.txt. HYDRA_FULL_ERROR=1 prints
tracebacks instead.
"""

from __future__ import annotations

import sys

from uam_torchrl import cli

if __name__ == "__main__":
    sys.exit(cli.main())

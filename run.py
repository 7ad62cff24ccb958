"""Train and evaluate one configuration:

    python run.py algo=commnet_ctde obs=pomdp            # the paper's proposed setting
    python run.py algo=dnn obs=fomdp train=smoke seed=1  # any group choice, any key override
    python run.py -m algo=commnet_ctde,dnn seed=0,1,2    # a Hydra multirun sweep
    python run.py resume=outputs/<date>/<run>            # continue a killed run where it stopped

Outputs (in the Hydra run directory): metrics.json, eval_episodes.csv, train_log.csv,
checkpoints/, and the logger backends' files. A single run is checked before anything is created
(uam_torchrl/cli.py): a refusal is one line on stderr and exit code 2; a run that fails while
running exits 1 with its traceback in error.txt. HYDRA_FULL_ERROR=1 prints tracebacks instead.
"""

from __future__ import annotations

import sys
import traceback
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from uam_torchrl import cli, rundir
from uam_torchrl.config import register_configs, to_run_config
from uam_torchrl.train import train

register_configs()


@hydra.main(version_base=None, config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    try:
        return run_one(cfg)
    except BaseException as error:
        # Sweeps go on past a failed job; the report names it and quotes this file.
        resumed = cfg.get("resume")
        run_dir = Path(resumed) if resumed and Path(resumed).is_dir() else Path(HydraConfig.get().runtime.output_dir)
        if not rundir.is_finished(run_dir):  # never touch a finished run's directory
            (run_dir / rundir.ERROR).write_text(traceback.format_exc())
            error.add_note(f"(traceback in {run_dir / rundir.ERROR})")
        raise


def run_one(cfg: DictConfig) -> float:
    run = to_run_config(cfg)
    if run.threads is not None:
        torch.set_num_threads(run.threads)
    if run.resume is not None:
        run_dir = Path(run.resume)
        # The run continues with its own config: its checkpoint's, else config.yaml's (killed before
        # its first checkpoint, so it starts again from the beginning).
        checkpoint, saved = cli.take_checked_resume(run_dir)
        run = to_run_config(saved)  # threads= given beside resume= was applied above
        print(f"resuming {run.algo.name} ({run.env.obs_mode}) in {run_dir}")
        metrics = train(run, run_dir, resume=True, checkpoint=checkpoint)
        (run_dir / rundir.ERROR).unlink(missing_ok=True)  # an earlier failed attempt's, now outdated
    else:
        run_dir = Path(HydraConfig.get().runtime.output_dir)
        # Multirun jobs are not preflighted: the same check, past what Hydra itself just wrote there.
        cli.refuse_used_run_dir(run_dir, key="run directory", made_by_hydra=rundir.MADE_BY_HYDRA)
        rundir.write_text_atomic(run_dir / rundir.CONFIG, OmegaConf.to_yaml(OmegaConf.structured(run)))
        metrics = train(run, run_dir)
    print(
        f"{run.algo.name} ({run.env.obs_mode}, seed {run.seed}): {metrics['services_per_episode']:.2f} "
        f"services per episode over {metrics['episodes']} evaluation episodes -> {run_dir / rundir.METRICS}"
    )
    return metrics["services_per_episode"]


if __name__ == "__main__":
    sys.exit(cli.main(main))

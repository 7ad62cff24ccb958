"""Training logs: a CSV file always (dashboards are rebuilt from it offline), TensorBoard and
wandb (offline mode) on request, through TorchRL's loggers."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from uam_torchrl.config import LoggerConfig

TRAIN_LOG = "train_log.csv"


class CSVLog:
    """One row per iteration; appends on resume, and widens the header if new columns appear."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.columns: list[str] = []
        if self.path.is_file():
            with self.path.open() as f:
                self.columns = next(csv.reader(f), [])

    def write(self, row: dict[str, float]) -> None:
        new = [k for k in row if k not in self.columns]
        if new:
            rows = self.read() if self.columns else []
            self.columns += new
            with self.path.open("w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=self.columns)
                writer.writeheader()
                writer.writerows(rows)
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.columns).writerow(row)

    def read(self) -> list[dict[str, str]]:
        if not self.path.is_file():
            return []
        with self.path.open() as f:
            return list(csv.DictReader(f))


class RunLogger:
    def __init__(self, run_dir: str | Path, config: LoggerConfig, experiment_name: str, hparams: dict):
        run_dir = Path(run_dir)
        self.csv = CSVLog(run_dir / TRAIN_LOG)
        self.backends = []
        if config.tensorboard:
            from torchrl.record.loggers import TensorboardLogger

            self.backends.append(TensorboardLogger(exp_name=experiment_name, log_dir=str(run_dir / "tensorboard")))
        if config.wandb:
            from torchrl.record.loggers import WandbLogger

            self.backends.append(WandbLogger(exp_name=experiment_name, save_dir=str(run_dir), project=config.project,
                                             offline=config.wandb_mode == "offline", config=hparams))

    def close(self) -> None:
        for backend in self.backends:
            experiment = getattr(backend, "experiment", None)
            if hasattr(experiment, "finish"):  # wandb: flush the offline run
                experiment.finish()
            elif hasattr(experiment, "close"):  # tensorboard SummaryWriter
                experiment.close()

    def log(self, step: int, row: dict[str, float]) -> None:
        self.csv.write(row)
        for backend in self.backends:
            for name, value in row.items():
                if isinstance(value, (int, float)) and math.isfinite(value):
                    backend.log_scalar(name, value, step=step)

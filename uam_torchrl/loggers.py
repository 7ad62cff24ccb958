"""Training logs: a CSV file always (dashboards are rebuilt from it offline), TensorBoard and
wandb (offline mode) on request, through TorchRL's loggers.

train_log.csv keeps plain column names (the report, bench/ and earlier runs read them). The
backends get them namespaced: ``train/<column>`` for what the iteration's episodes and updates
gave, ``time/<column>`` for its timings, and ``eval/<metric>`` for the final evaluation's scalars
(metrics.json), logged once at the last iteration."""

from __future__ import annotations

import csv
import math
import uuid
from pathlib import Path

from uam_torchrl.config import LoggerConfig
from uam_torchrl.rundir import TENSORBOARD, TRAIN_LOG, WANDB, WANDB_RUN_ID, write_rows_atomic, write_text_atomic


class CSVLog:
    """One row per iteration; appends on resume (after ``cut_after`` the checkpoint's iteration), and
    widens the header if new columns appear."""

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

    def cut_after(self, iteration: int) -> int:
        """Drop the rows of iterations after ``iteration`` (logged after the checkpoint a run resumes
        from, so they would appear twice); returns how many were dropped."""
        rows = self.read()
        kept = [row for row in rows if int(float(row["iteration"])) <= iteration]
        if len(kept) < len(rows):
            write_rows_atomic(self.path, self.columns, ([row.get(c, "") for c in self.columns] for row in kept))
        return len(rows) - len(kept)

    def read(self) -> list[dict[str, str]]:
        if not self.path.is_file():
            return []
        with self.path.open() as f:
            return list(csv.DictReader(f))


def _tensorboard(experiment_name: str, log_dir: str, purge_step: int | None):
    """TorchRL's TensorboardLogger whose writer drops the events at and after ``purge_step`` (a
    resumed run logs those iterations again)."""
    from torchrl.record.loggers import TensorboardLogger

    class ResumedTensorboardLogger(TensorboardLogger):
        def _create_experiment(self):
            from torch.utils.tensorboard import SummaryWriter

            return SummaryWriter(log_dir=str(Path(self.log_dir) / self.exp_name), purge_step=purge_step)

    return ResumedTensorboardLogger(exp_name=experiment_name, log_dir=log_dir)


def _set_aside_interrupted_wandb_runs(run_dir: Path) -> None:
    """An offline wandb run cannot be cut back to a step. A resumed run therefore starts a new one
    holding the whole history, and the interrupted attempts move to ``wandb/interrupted/`` (kept, but
    out of ``wandb sync <run dir>/wandb/offline-run-*``)."""
    earlier = sorted((run_dir / WANDB).glob("offline-run-*"))
    if earlier:
        (run_dir / WANDB / "interrupted").mkdir(exist_ok=True)
        for attempt in earlier:
            attempt.rename(run_dir / WANDB / "interrupted" / attempt.name)


TIME_COLUMNS = ("agent_frames_per_s", "collect_s", "update_s")


def backend_name(column: str) -> str:
    """The name a train_log.csv column has in TensorBoard and wandb."""
    return f"{'time' if column in TIME_COLUMNS else 'train'}/{column}"


def _wandb_run_id(run_dir: Path) -> str:
    """The run's wandb id, made at its first start and kept in wandb/run_id: every attempt of a
    resumed run logs under it, so `wandb sync` shows one run."""
    path = run_dir / WANDB_RUN_ID
    if path.is_file():
        return path.read_text().strip()
    path.parent.mkdir(parents=True, exist_ok=True)
    run_id = uuid.uuid4().hex[:12]
    write_text_atomic(path, run_id + "\n")
    return run_id


def _numbers(row: dict) -> dict[str, float]:
    """A CSV row's finite numbers (what was logged to the backends)."""
    values = {}
    for name, text in row.items():
        try:
            value = float(text)
        except (TypeError, ValueError):
            continue
        if math.isfinite(value):
            values[name] = value
    return values


class RunLogger:
    """CSV always, TensorBoard and wandb on request. ``resumed_at``: the iteration of the checkpoint
    a resumed run starts from; the CSV rows and TensorBoard events after it are dropped first, and
    the new wandb run is given the kept rows again (see _set_aside_interrupted_wandb_runs)."""

    def __init__(
        self,
        run_dir: str | Path,
        config: LoggerConfig,
        experiment_name: str,
        hparams: dict,
        resumed_at: int | None = None,
    ):
        run_dir = Path(run_dir)
        self.csv = CSVLog(run_dir / TRAIN_LOG)
        if resumed_at is not None:
            self.csv.cut_after(resumed_at)
        self.backends = []
        if config.tensorboard:
            self.backends.append(
                _tensorboard(
                    experiment_name, str(run_dir / TENSORBOARD), None if resumed_at is None else resumed_at + 1
                )
            )
        if config.wandb:
            from torchrl.record.loggers import WandbLogger

            offline = config.wandb_mode == "offline"
            if resumed_at is not None and offline:
                _set_aside_interrupted_wandb_runs(run_dir)
            wandb = WandbLogger(
                exp_name=experiment_name,
                save_dir=str(run_dir),
                id=_wandb_run_id(run_dir),
                project=config.project,
                offline=offline,
                config=hparams,
            )
            self.backends.append(wandb)
            # Offline, the new attempt's files must hold the whole history; online, the server's run
            # of this id already holds it (the iterations between the checkpoint and the kill come
            # again, with the same values: the resume is exact).
            if resumed_at is not None and offline:
                for row in self.csv.read():
                    self._send(wandb, int(float(row["iteration"])), _numbers(row))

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
            self._send(backend, step, row)

    def log_evaluation(self, step: int, metrics: dict) -> None:
        """The evaluation's scalars (metrics.json's top level) as eval/<name>, at ``step``."""
        scalars = {f"eval/{name}": value for name, value in _finite_scalars(metrics).items()}
        for backend in self.backends:
            backend.log_metrics(scalars, step=step)

    @staticmethod
    def _send(backend, step: int, row: dict[str, float]) -> None:
        backend.log_metrics({backend_name(name): value for name, value in _finite_scalars(row).items()}, step=step)


def _finite_scalars(values: dict) -> dict[str, float]:
    """The finite numbers among ``values`` (nested entries, strings and flags left out)."""
    return {
        name: float(value)
        for name, value in values.items()
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    }

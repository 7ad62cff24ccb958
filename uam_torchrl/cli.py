"""run.py's front door, one way: the command line is composed once, checked, and run with that
composed config; every refusal is one line.

A single run (:func:`prepare`) is composed by Hydra's config loader and checked for all a start can
refuse before anything is created: the composition itself (unknown group choice or key, wrong
type), every config value, the device, the map (the env is built once), the algorithm against the
env, the run directory, and for ``resume=`` the checkpoint. :func:`launch` then hands that same
composed config to Hydra's job runner, which makes the run directory, writes ``.hydra/`` and
``run.log``, and calls the run (:func:`run_checked`) with the checked RunConfig. A resume runs in
its own directory without rewriting its ``.hydra/``.

A multirun (``-m``) goes to Hydra's sweeper, and each job is composed and checked on its own
(:func:`sweep_job`): a job that fails writes ``error.txt`` and the report names it, while the other
jobs go on; the first failure is reported after the sweep. Hydra's other flags (``--cfg``,
``--help``, ...) go to Hydra's own command line.

Exit codes: 0 done, 2 refused before anything was created, 1 failed while running (the traceback is
in the run's ``error.txt``). ``HYDRA_FULL_ERROR=1`` shows every traceback instead.
"""

from __future__ import annotations

import contextlib
import functools
import json
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf, read_write

from uam_torchrl import rundir
from uam_torchrl.components import GROUPS
from uam_torchrl.errors import FAILED, REFUSED, full_errors, one_line

if TYPE_CHECKING:
    from uam_torchrl.config import RunConfig

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
# Keys a resume accepts beside resume=: how it runs, never what it computes.
RESUME_KEEPS = ("threads",)


def algorithm_presets() -> list[str]:
    """The algorithms by name: conf/algo/<name>.yaml, each a trainer, an actor and a critic."""
    return sorted(path.stem for path in (CONF_DIR / "algo").glob("*.yaml"))


def preset_components(name: str) -> dict[str, str]:
    """The trainer, actor and critic choices preset ``name`` picks (its defaults list)."""
    import yaml

    raw = yaml.safe_load((CONF_DIR / "algo" / f"{name}.yaml").read_text())
    return {next(iter(entry)).lstrip("/"): next(iter(entry.values())) for entry in raw["defaults"]}


def untrained_presets() -> tuple[str, ...]:
    """The presets that learn nothing (their trainer does not train): the baselines."""
    from uam_torchrl.components import is_trainable

    return tuple(name for name in algorithm_presets() if not is_trainable(preset_components(name)["trainer"]))


def _quote(value: str) -> str:
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


@contextlib.contextmanager
def _hydra():
    """Hydra's app over conf/, named ``run`` as run.py's jobs are (run.log, hydra.job.name); Hydra's
    global state is cleared after, as its compose API does."""
    from hydra import version
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.global_hydra import GlobalHydra

    from uam_torchrl.config import register_configs

    version.setbase(None)  # as @hydra.main(version_base=None): this Hydra's defaults (no chdir)
    register_configs()
    GlobalHydra.instance().clear()
    try:
        yield Hydra.create_main_hydra2(task_name="run", config_search_path=create_config_search_path(str(CONF_DIR)))
    finally:
        GlobalHydra.instance().clear()


def compose_config(overrides: list[str]) -> DictConfig:
    """The run's config with its ``hydra`` node, composed as Hydra composes a single run."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    with _hydra() as hydra:
        cfg = hydra.compose_config("config", overrides, run_mode=RunMode.RUN, with_log_configuration=False)
    HydraConfig.instance().set_config(cfg)  # ${hydra:...} resolves as in the run (name_composition)
    return cfg


def composed_run(cfg: DictConfig) -> RunConfig:
    """The typed run config of a composed config (:func:`compose_config`), its ``hydra`` node left out."""
    from uam_torchrl.config import to_run_config

    return to_run_config(OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"]))


def name_composition(argv: list[str]) -> list[str]:
    """A run that swaps its preset's trainer, actor or critic (``algo=commnet_mappo actor=hybrid``)
    is named for what it is, ``commnet_mappo+actor.hybrid``, in its directory, metrics and report
    rows, unless ``algo.name=`` names it; swept choices (``-m actor=commnet,hybrid``) name each job."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:  # Hydra's own flags (--cfg job, -m) and anything unparsable are Hydra's to handle
        overrides = OverridesParser.create().parse_overrides([a for a in argv if "=" in a and not a.startswith("-")])
    except HydraException:
        return argv
    keys = [o.key_or_group.lstrip("+~") for o in overrides]
    swapped = [k for k in dict.fromkeys(keys) if k in GROUPS]
    if not swapped or "algo.name" in keys:
        return argv
    name = "${hydra:runtime.choices.algo}" + "".join(f"+{g}.${{hydra:runtime.choices.{g}}}" for g in swapped)
    return [*argv, f"algo.name={_quote(name)}"]


def resume_config(run_dir: Path) -> tuple[dict | None, DictConfig | dict]:
    """(the checkpoint to continue from or None, the run's own config): from the newest checkpoint
    that loads, else from config.yaml or Hydra's record of it (killed before its first checkpoint)."""
    from uam_torchrl.checkpoint import load_checkpoint

    try:
        state = load_checkpoint(run_dir)
        return state, state["config"]
    except FileNotFoundError:
        saved = rundir.saved_config(run_dir)
        if saved is None and (run_dir / rundir.HYDRA_DIR).is_dir():
            raise FileNotFoundError(
                f"resume={run_dir}: no checkpoint and no config.yaml there: a job killed before Hydra wrote its "
                f"config, so nothing to resume; start it again with hydra.run.dir={run_dir}"
            ) from None
        if saved is None:
            raise FileNotFoundError(
                f"resume={run_dir}: no checkpoint and no config.yaml there, so not a run directory of this project"
            ) from None
        return None, OmegaConf.load(saved)


def refuse_seed_beside_seeds(keys: list[str]) -> None:
    """``seed=`` names one run and ``seeds=[...]`` the runs trained together: one or the other."""
    given = {key.lstrip("+~") for key in keys}
    if {"seed", "seeds"} <= given:
        raise ValueError(
            "seed beside seeds is not allowed: seeds=[...] trains each of its seeds (seed=<k> is one run); "
            "give one of them"
        )


def refuse_used_run_dir(run_dir: Path, *, key: str, made_by_hydra: tuple[str, ...] = ()) -> None:
    """A new run needs a new or empty directory (``made_by_hydra``: what Hydra itself wrote there
    before the task started); raises FileExistsError naming what is there."""
    if not run_dir.exists():
        return
    held = (
        sorted(p.name for p in run_dir.iterdir() if p.name not in made_by_hydra) if run_dir.is_dir() else [run_dir.name]
    )
    shown = ", ".join(held[:4]) + (", ..." if len(held) > 4 else "")
    where = f"{key} = {str(run_dir)!r}"
    if rundir.METRICS in held:
        raise FileExistsError(
            f"{where} holds a finished run (metrics.json); its results are never overwritten: choose a new directory"
        )
    if rundir.run_records(run_dir, held):
        raise FileExistsError(
            f"{where} holds a run that did not finish ({shown}); it is never "
            f"overwritten: use resume={run_dir} to continue it, or a new directory"
        )
    if set(held) - set(rundir.MADE_BY_HYDRA):
        raise FileExistsError(f"{where} already holds {shown}; a new run needs a new or empty directory")


def _check_buildable(run) -> None:
    """What training needs of the config, the env (map, demand against the map) and the algorithm
    against the env's specs."""
    from uam_torchrl.algorithms import build_algorithm
    from uam_torchrl.env import UAMEnv
    from uam_torchrl.env.config import keys_as_typed
    from uam_torchrl.memory import check_evaluation_fits, check_training_fits, env_step_bytes

    run.validate_training()
    with keys_as_typed("env"):  # the env's checks against its map, in the command line's words
        env = UAMEnv(run.env, num_envs=1, device=run.device, seed=run.seed)
    build_algorithm(run, env)
    # Before hours of training: its batches, and the evaluation at its end, must fit in memory.
    step_bytes = env_step_bytes(env)
    check_training_fits(step_bytes, env.num_steps, run)
    check_evaluation_fits(step_bytes, env.num_steps, run.eval, run.device)


@dataclass
class Prepared:
    """A single run, composed once and checked: what :func:`launch` runs."""

    cfg: DictConfig  # the composed config, hydra node included, run directory resolved
    run: object  # the checked RunConfig (for a resume, the run's own)
    run_dir: Path
    checkpoint: dict | None = None  # a resume's checkpoint (None: from the start)
    resumed: bool = False
    threads: int | None = None  # the command line's threads=, which a resume may change


def prepare(argv: list[str]) -> Prepared:
    """Compose and check the single run ``argv`` describes. Raises (with a message naming the value,
    key or file, and what is allowed) on any refusal; nothing is created."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from uam_torchrl.config import to_run_config

    parsed = OverridesParser.create().parse_overrides(argv)
    keys = [o.key_or_group for o in parsed]
    refuse_seed_beside_seeds(keys)
    resume = next((o.value() for o in parsed if o.key_or_group == "resume"), None)
    if resume is None:
        cfg = compose_config(argv)
        run = composed_run(cfg)
        _check_buildable(run)
        run_dir = Path(str(cfg.hydra.run.dir))  # resolved once: the directory checked is the one made
        refuse_used_run_dir(run_dir, key="hydra.run.dir")
        with read_write(cfg.hydra):
            cfg.hydra.run.dir = str(run_dir)
        return Prepared(cfg, run, run_dir, threads=run.threads)
    extra = [k for k in keys if k != "resume" and k.lstrip("+~") not in RESUME_KEEPS]
    if extra:
        raise ValueError(
            f"{', '.join(extra)} beside resume={resume} is not allowed: a resumed run continues "
            f"with its own config (only {', '.join(RESUME_KEEPS)} may be given)"
        )
    run_dir = Path(str(resume))
    # Hydra runs in the resumed directory (no extra outputs/<date>/ one) and leaves its .hydra/ record alone.
    cfg = compose_config([*argv, f"hydra.run.dir={_quote(str(run_dir))}", "hydra.output_subdir=null"])
    given = composed_run(cfg)
    if not run_dir.is_dir():
        raise FileNotFoundError(
            f"resume = {resume!r}: no such directory; expected a run directory (outputs/<date>/<run>)"
        )
    if rundir.is_finished(run_dir):
        raise FileExistsError(
            f"resume = {resume!r} is a finished run (metrics.json is written): nothing to "
            "resume, and its results are never overwritten"
        )
    # The run continues with its own config: its checkpoint's, else config.yaml's (killed before
    # its first checkpoint, so it starts again from the beginning).
    checkpoint, saved = resume_config(run_dir)
    run = to_run_config(saved)
    _check_buildable(run)
    threads = given.threads if given.threads is not None else run.threads  # the run's own, unless given
    return Prepared(cfg, run, run_dir, checkpoint=checkpoint, resumed=True, threads=threads)


def run_checked(prepared: Prepared) -> float:
    """Train and evaluate a prepared run in its directory (Hydra's job runner made it); returns the
    services per episode. A failure writes its traceback to the run's error.txt, unless the run
    had finished (a finished run's directory is never touched)."""
    import torch

    from uam_torchrl.train import train

    run, run_dir = prepared.run, prepared.run_dir
    try:
        if prepared.threads is not None:
            torch.set_num_threads(prepared.threads)
        if prepared.resumed:
            print(f"resuming {run.algo.name} ({run.env.obs_mode}) in {run_dir}")
            metrics = train(run, run_dir, resume=True, checkpoint=prepared.checkpoint)
            (run_dir / rundir.ERROR).unlink(missing_ok=True)  # an earlier failed attempt's, now outdated
        else:
            rundir.write_text_atomic(run_dir / rundir.CONFIG, OmegaConf.to_yaml(OmegaConf.structured(run)))
            metrics = train(run, run_dir)
            (run_dir / rundir.ERROR).unlink(missing_ok=True)  # a sweep job's earlier refusal, now outdated
    except BaseException as error:
        # Sweeps go on past a failed job; the report names it and quotes this file.
        if run_dir.is_dir() and not rundir.is_finished(run_dir):
            (run_dir / rundir.ERROR).write_text(traceback.format_exc())
            error.add_note(f"(traceback in {run_dir / rundir.ERROR})")
        raise
    if run.seeds is None:
        print(
            f"{run.algo.name} ({run.env.obs_mode}, seed {run.seed}): {metrics['services_per_episode']:.2f} "
            f"services per episode over {metrics['episodes']} evaluation episodes -> {run_dir / rundir.METRICS}"
        )
    else:
        for seed, seed_metrics in metrics["seeds"].items():
            print(
                f"{run.algo.name} ({run.env.obs_mode}, seed {seed}): {seed_metrics['services_per_episode']:.2f} "
                f"services per episode -> {rundir.seed_dir(run_dir, seed) / rundir.METRICS}"
            )
    return metrics["services_per_episode"]


def _job_returning_errors(job: Callable[[Prepared], object], prepared: Prepared, _cfg) -> object:
    """Hydra's task function: the job's value, or the exception it raised (so Hydra prints nothing
    of its own and the caller reports it in one line)."""
    try:
        return job(prepared)
    except Exception as error:
        return error


def launch(prepared: Prepared, job: Callable[[Prepared], object] = run_checked) -> object:
    """Run ``job`` on a prepared run through Hydra's job runner, with the config composed once:
    it makes the run directory, writes ``.hydra/`` (not for a resume) and ``run.log``."""
    from hydra._internal.callbacks import Callbacks
    from hydra.core.utils import run_job
    from hydra.types import HydraContext, RunMode

    cfg = prepared.cfg
    with read_write(cfg.hydra):
        cfg.hydra.mode = RunMode.RUN
    with _hydra() as hydra:  # its config loader serves the job's callbacks; the config is the one composed
        done = run_job(
            task_function=functools.partial(_job_returning_errors, job, prepared),
            config=cfg,
            job_dir_key="hydra.run.dir",
            job_subdir_key=None,
            hydra_context=HydraContext(config_loader=hydra.config_loader, callbacks=Callbacks(cfg)),
        )
    value = done.return_value
    if isinstance(value, BaseException):
        raise value
    return value


def sweep_job(cfg: DictConfig) -> object:
    """One job of a multirun, composed by Hydra's sweeper and checked on its own. A sweep run again
    on its directory continues: a job whose run finished is skipped (its directory untouched), a job
    whose run was cut (or failed) resumes it, provided it holds this job's config; a directory that
    holds another config's run, or anything else, is refused and left as it is. Hydra's ``.hydra/``
    record is written here, for a new run only (the sweep runs with ``hydra.output_subdir=null``).
    Returns the job's services, or the exception it failed with (see :func:`_job_returning_errors`)."""
    import dataclasses

    from hydra.core.hydra_config import HydraConfig

    from uam_torchrl.config import to_run_config

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    # A run started there once it wrote config.yaml; an earlier attempt refused at its check (or
    # killed before) left only Hydra's record and error.txt, and the job starts anew.
    held = [p.name for p in run_dir.iterdir() if p.name not in (*rundir.MADE_BY_HYDRA, rundir.ERROR)]
    fresh = not rundir.run_records(run_dir, held)
    task_keys = [str(override).split("=", 1)[0] for override in HydraConfig.get().overrides.task]
    try:
        if fresh:
            refuse_used_run_dir(run_dir, key="run directory", made_by_hydra=(*rundir.MADE_BY_HYDRA, rundir.ERROR))
            _write_hydra_record(cfg, run_dir)  # before the check: a refused job is a failed run for the report
            refuse_seed_beside_seeds(task_keys)
            run = to_run_config(cfg)
            return _job_returning_errors(run_checked, Prepared(cfg, run, run_dir, threads=run.threads), cfg)
        refuse_seed_beside_seeds(task_keys)
        run = to_run_config(cfg)
        checkpoint, saved = (
            (None, OmegaConf.load(rundir.saved_config(run_dir)))
            if rundir.is_finished(run_dir)
            else resume_config(run_dir)
        )
        used = to_run_config(saved)
    except Exception as error:
        if fresh:
            (run_dir / rundir.ERROR).write_text(traceback.format_exc())
            error.add_note(f"(traceback in {run_dir / rundir.ERROR})")
        return error
    if dataclasses.replace(used, threads=run.threads) != run:
        return FileExistsError(
            f"run directory = {str(run_dir)!r} holds a run of another config than this job's; it is never "
            "overwritten: continue the sweep with its own overrides, or use a new hydra.sweep.dir"
        )
    if rundir.is_finished(run_dir):
        print(f"{run.algo.name} ({run.env.obs_mode}, seed {run.seed}): finished in {run_dir}, skipped")
        return _finished_services(run_dir)
    prepared = Prepared(cfg, used, run_dir, checkpoint=checkpoint, resumed=True, threads=run.threads)
    return _job_returning_errors(run_checked, prepared, cfg)


def _finished_services(run_dir: Path) -> float:
    """A finished run's services per episode (a run of seeds: its seeds' mean)."""
    seeds = rundir.run_seeds(run_dir)
    dirs = [rundir.seed_dir(run_dir, seed) for seed in seeds] if seeds else [run_dir]
    values = [float(json.loads((d / rundir.METRICS).read_text())["services_per_episode"]) for d in dirs]
    return sum(values) / len(values)


def _write_hydra_record(cfg: DictConfig, run_dir: Path) -> None:
    """What Hydra's job runner writes into ``.hydra/`` (the job's config, Hydra's, the overrides)."""
    from hydra.core.hydra_config import HydraConfig

    hydra_cfg = HydraConfig.get()
    record = run_dir / rundir.HYDRA_DIR
    record.mkdir(exist_ok=True)
    for name, node in (
        (rundir.CONFIG, cfg),
        ("hydra.yaml", OmegaConf.create({"hydra": hydra_cfg})),
        ("overrides.yaml", hydra_cfg.overrides.task),
    ):
        rundir.write_text_atomic(record / name, OmegaConf.to_yaml(node))


def _sweep(args) -> None:
    """A multirun: every job runs; the first that failed is raised afterwards."""
    with _hydra() as hydra:
        # .hydra/ is sweep_job's to write: never into a finished run's or another config's directory
        overrides = [*args.overrides, "hydra.mode=MULTIRUN", "hydra.output_subdir=null"]
        returns = hydra.multirun("config", sweep_job, overrides)
    for batch in returns:
        for job in batch:
            if isinstance(job.return_value, BaseException):
                raise job.return_value


def main(argv: list[str] | None = None, *, job: Callable[[Prepared], object] = run_checked) -> int:
    """run.py on ``argv`` (default: the command line); returns the exit code and prints any error
    as one line on stderr (HYDRA_FULL_ERROR=1: raises). ``job`` is what a prepared single run does."""
    from hydra._internal.utils import _run_hydra, get_args_parser

    argv = list(sys.argv[1:] if argv is None else argv)
    show_tracebacks = full_errors()
    try:
        argv = name_composition(argv)
        parser = get_args_parser()
        args = parser.parse_args(argv)
        if args.cfg is not None or args.help or args.hydra_help or args.info is not None or args.shell_completion:
            # --cfg, --help, --info, ...: Hydra's own command line prints; nothing runs.
            from uam_torchrl.config import register_configs

            register_configs()
            args.config_dir = args.config_dir or str(CONF_DIR)
            args.overrides.append("hydra.job.name=run")  # as run.py's jobs are named, not after this module
            _run_hydra(args=args, args_parser=parser, task_function=sweep_job, config_path=None, config_name="config")
            return 0
        other = {"--config-path": args.config_path, "--config-name": args.config_name, "--config-dir": args.config_dir}
        other["--experimental-rerun"] = args.experimental_rerun
        given = [flag for flag, value in other.items() if value]
        if given:
            raise ValueError(
                f"{given[0]} is not allowed: run.py composes conf/config.yaml; choose presets and values with "
                "overrides (algo=<name>, +experiment=<name>, key=value)"
            )
        multirun = args.multirun or any(a.replace(" ", "").lower() == "hydra.mode=multirun" for a in args.overrides)
        prepared = None if multirun else prepare(args.overrides)
    except Exception as error:
        if show_tracebacks:
            raise
        print(f"run.py: error: {one_line(error)}", file=sys.stderr)
        return REFUSED
    try:
        _sweep(args) if multirun else launch(prepared, job)
    except Exception as error:
        if show_tracebacks:
            raise
        print(f"run.py: error: {one_line(error)}", file=sys.stderr)
        return FAILED
    return 0

"""run.py's front door: a run is composed and checked before Hydra creates anything, and every
refusal is one line.

Hydra makes the run directory, writes ``.hydra/`` and opens ``run.log`` before the task function
starts, so a refusal found there has already touched the disk (a stray directory for a bad value, a
rewritten ``.hydra/config.yaml`` in a finished run). :func:`preflight` therefore composes the same
overrides with Hydra's compose API and checks all a start can refuse: the composition itself
(unknown group choice or key, wrong type), every config value, the device, the map (the env is
built once), the algorithm against the env, the run directory, and for ``resume=`` the checkpoint.
Only then does Hydra run. A resume runs in its own directory without rewriting its ``.hydra/``.

A multirun is not checked up front: each job fails on its own, writes ``error.txt`` and the report
names it, while the other jobs go on.

Exit codes: 0 done, 2 refused before anything was created, 1 failed while running (the traceback is
in the run's ``error.txt``). ``HYDRA_FULL_ERROR=1`` shows every traceback instead.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable

from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from uam_torchrl import rundir

REFUSED, FAILED = 2, 1
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
# Keys a resume accepts beside resume=: how it runs, never what it computes.
RESUME_KEEPS = ("threads",)

# run dir -> what preflight loaded for it: (checkpoint or None, the run's config)
_checked_resume: dict[Path, tuple[dict | None, DictConfig | dict]] = {}


def algorithm_presets() -> list[str]:
    """The algorithms by name: conf/algo/<name>.yaml, each a trainer, an actor and a critic."""
    return sorted(path.stem for path in (CONF_DIR / "algo").glob("*.yaml"))


def full_errors() -> bool:
    return os.environ.get("HYDRA_FULL_ERROR", "").strip() not in ("", "0")


def one_line(error: BaseException) -> str:
    """An exception as one line: its message (a Hydra/OmegaConf error with its cause), lists that
    Hydra prints one per line joined by commas, OmegaConf's ``object_type=`` lines dropped."""
    parts = [error.args[0] if isinstance(error, KeyError) and error.args else str(error)]
    cause = error.__cause__
    if cause is not None and type(cause).__module__.startswith("omegaconf") and str(cause) not in parts[0]:
        parts.append(str(cause))
    parts.extend(getattr(error, "__notes__", []))
    pieces: list[str] = []
    listing = False
    for line in "\n".join(parts).splitlines():
        text = line.strip()
        if text.startswith("Config search path:"):  # Hydra's own search path: not the user's mistake
            break
        if not text or text.startswith("object_type="):
            continue
        if listing and " " not in text:
            if text != "schema":  # each group's schema is stored as an option; it is not a choice
                pieces[-1] += (" " if pieces[-1].endswith(":") else ", ") + text
            continue
        listing = text.endswith(":")
        pieces.append(text)
    message = " ".join(pieces) or type(error).__name__
    if not isinstance(error, (ValueError, TypeError, KeyError, OSError, HydraException, OmegaConfBaseException)):
        message = f"{type(error).__name__}: {message} (HYDRA_FULL_ERROR=1 shows the traceback)"
    return message


def _hydra_flags(argv: list[str]) -> bool:
    """Anything Hydra's own parser handles (-m, --cfg, --help, ...): not a plain single run."""
    return any(arg.startswith("-") for arg in argv) or any(
        arg.replace(" ", "").lower() == "hydra.mode=multirun" for arg in argv
    )


def _quote(value: str) -> str:
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


def compose_config(overrides: list[str]) -> DictConfig:
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig

    from uam_torchrl.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None, job_name="run"):
        cfg = compose("config", overrides=overrides, return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)  # ${hydra:...} resolves as in the run (name_composition)
    return cfg


COMPONENT_GROUPS = ("trainer", "actor", "critic")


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
    swapped = [k for k in dict.fromkeys(keys) if k in COMPONENT_GROUPS]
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


def take_checked_resume(run_dir: Path) -> tuple[dict | None, DictConfig | dict]:
    """What preflight loaded for this resume (loaded once per process), else loaded now."""
    checked = _checked_resume.pop(run_dir.resolve(), None)
    return checked if checked is not None else resume_config(run_dir)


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

    run.validate_training()
    build_algorithm(run, UAMEnv(run.env, num_envs=1, device=run.device, seed=run.seed))


def preflight(argv: list[str]) -> list[str]:
    """Check the single run ``argv`` describes; returns the overrides Hydra should run it with.
    Raises (with a message naming the value, key or file, and what is allowed) on any refusal."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from uam_torchrl.config import to_run_config

    keys = [o.key_or_group for o in OverridesParser.create().parse_overrides(argv)]
    cfg = compose_config(argv)
    hydra_cfg = cfg.hydra
    job = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    run = to_run_config(job)
    if run.resume is None:
        _check_buildable(run)
        refuse_used_run_dir(Path(str(hydra_cfg.run.dir)), key="hydra.run.dir")
        return argv
    run_dir = Path(run.resume)
    extra = [k for k in keys if k != "resume" and k.lstrip("+~") not in RESUME_KEEPS]
    if extra:
        raise ValueError(
            f"{', '.join(extra)} beside resume={run.resume} is not allowed: a resumed run continues "
            f"with its own config (only {', '.join(RESUME_KEEPS)} may be given)"
        )
    if not run_dir.is_dir():
        raise FileNotFoundError(
            f"resume = {run.resume!r}: no such directory; expected a run directory (outputs/<date>/<run>)"
        )
    if rundir.is_finished(run_dir):
        raise FileExistsError(
            f"resume = {run.resume!r} is a finished run (metrics.json is written): nothing to "
            "resume, and its results are never overwritten"
        )
    state, saved = resume_config(run_dir)
    resumed = to_run_config(saved)
    _check_buildable(resumed)
    _checked_resume[run_dir.resolve()] = state, saved
    # Hydra runs in the resumed directory (no extra outputs/<date>/ one) and leaves its .hydra/ record alone.
    return [*argv, f"hydra.run.dir={_quote(str(run_dir))}", "hydra.output_subdir=null"]


def main(hydra_main: Callable[[], object], argv: list[str] | None = None) -> int:
    """Run ``hydra_main`` (run.py's @hydra.main function) on ``argv`` after :func:`preflight`;
    returns the exit code and prints any error as one line on stderr (HYDRA_FULL_ERROR=1: raises)."""
    from uam_torchrl.legacy import upgrade_overrides

    argv = list(sys.argv[1:] if argv is None else argv)
    show_tracebacks = full_errors()
    try:
        argv = name_composition(upgrade_overrides(argv))
        if not _hydra_flags(argv):
            argv = preflight(argv)
    except Exception as error:
        if show_tracebacks:
            raise
        print(f"run.py: error: {one_line(error)}", file=sys.stderr)
        return REFUSED
    saved_argv, saved_flag = sys.argv, os.environ.get("HYDRA_FULL_ERROR")
    sys.argv = [sys.argv[0], *argv]
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing; reported below
    try:
        hydra_main()
    except Exception as error:
        if show_tracebacks:
            raise
        print(f"run.py: error: {one_line(error)}", file=sys.stderr)
        return FAILED
    finally:
        sys.argv = saved_argv
        if saved_flag is None:
            del os.environ["HYDRA_FULL_ERROR"]
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_flag
    return 0

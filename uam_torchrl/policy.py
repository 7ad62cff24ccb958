"""A saved policy, loaded once for every caller: the evaluator, the video renderer and the study
scripts all get a run's config and its algorithm with the checkpoint's weights from
:func:`load_policy`.

Below ``evaluate`` and ``render`` in the import graph (it imports neither): both use it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from uam_torchrl.checkpoint import CheckpointError, load_checkpoint, saved_iterations
from uam_torchrl.config import RunConfig, to_run_config
from uam_torchrl.rundir import checkpoints_dir, iteration_file


@dataclass
class LoadedPolicy:
    """What a saved policy is: the run config it is built and evaluated with (the saved one, with
    any overrides), the algorithm holding the checkpoint's weights, and the checkpoint itself."""

    run: RunConfig
    algo: "Algorithm"  # noqa: F821 (uam_torchrl.algorithms, imported when the policy is built)
    state: dict
    path: Path  # what was loaded from: a run directory, a checkpoints folder or a .pt file
    env: "UAMEnv | None" = None  # noqa: F821 (the one-env env the algorithm was built on)
    # False where only the policy's weights fit (an evaluation on another map than the training's):
    # the critic, which evaluation never uses, keeps its initial weights.
    critic_loaded: bool = True

    @property
    def policy(self):
        """The algorithm's policy module (evaluation runs it with deterministic exploration)."""
        return self.algo.policy


def compose_on(saved: dict, overrides: list[str]) -> DictConfig:
    """A run's saved config with Hydra command-line ``overrides`` applied through Hydra's compose
    API: its override grammar, its types, and its refusal of a key the config does not have."""
    from hydra import compose, initialize_config_dir

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "run.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(saved)))
        with initialize_config_dir(config_dir=tmp, version_base=None, job_name="evaluate"):
            return compose("run", overrides=list(overrides))


def checkpoint_path(source: str | Path, iteration: int | None = None) -> Path:
    """The file or folder :func:`load_policy` loads: ``source`` itself, or with ``iteration`` that
    iteration's iter_XXXXXX.pt of the run directory (or checkpoints folder) ``source``."""
    source = Path(source)
    if iteration is None:
        return source
    if isinstance(iteration, bool) or not isinstance(iteration, int) or iteration < 0:
        raise ValueError(f"iteration = {iteration!r} is not allowed; expected an integer >= 0")
    if source.is_file():
        raise ValueError(f"iteration = {iteration} names a checkpoint of a run; {source} is one file already")
    path = iteration_file(checkpoints_dir(source), iteration)
    if not path.is_file():
        saved = saved_iterations(source)
        raise FileNotFoundError(
            f"iteration = {iteration}: no checkpoint {path}; "
            + (f"the run has iterations {saved}" if saved else f"{source} holds no iteration checkpoint")
        )
    return path


def run_config(state: dict, overrides: dict | list[str] | None = None) -> RunConfig:
    """The run config of checkpoint ``state``: its saved config, with ``overrides`` (Hydra overrides
    as on the command line, ["eval.episodes=100"], or a dict merged into it). ``env.map_file=<map>``
    on a run trained over generated cities (env=cities) evaluates on that one map: its cities are
    then off, unless the overrides set ``env.cities.enabled`` themselves."""
    if isinstance(overrides, (list, tuple)):
        overrides = list(overrides)
        trained_on_cities = bool(OmegaConf.select(OmegaConf.create(state["config"]), "env.cities.enabled"))
        names = [item.split("=", 1)[0].lstrip("+~") for item in overrides]
        if trained_on_cities and "env.map_file" in names and "env.cities.enabled" not in names:
            overrides.append("env.cities.enabled=false")
        config = compose_on(state["config"], overrides)
    else:
        config = OmegaConf.merge(OmegaConf.create(state["config"]), OmegaConf.create(overrides or {}))
    return to_run_config(config)


def load_policy(
    run_dir_or_checkpoint: str | Path,
    iteration: int | None = None,
    *,
    overrides: dict | list[str] | None = None,
) -> LoadedPolicy:
    """Load a saved policy: the checkpoint (a .pt file, or a run directory's or checkpoints folder's
    newest that loads, see ``load_checkpoint``; ``iteration``: that iteration's file of the run
    instead), its run config (``run_config``, with ``overrides``) and the algorithm built for that
    config on an evaluation env (``eval.seed``, one env), holding the checkpoint's weights."""
    path = checkpoint_path(run_dir_or_checkpoint, iteration)
    state = load_checkpoint(path)
    return built_policy(checked_run_config(state, overrides, path), state, path)


def checked_run_config(state: dict, overrides: dict | list[str] | None, path: str | Path) -> RunConfig:
    """:func:`run_config` of checkpoint ``state`` (loaded from ``path``); when it is refused and the
    checkpoint's own config is what this version refuses, the refusal names the file, not the
    user's overrides (checked only then: the config is validated once when it is fine)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from uam_torchrl.errors import one_line

    refusals = (ValueError, TypeError, KeyError, HydraException, OmegaConfBaseException)
    try:
        return run_config(state, overrides)
    except refusals:
        try:  # on this machine's CPU: whether the run's device is here is this machine's, not the file's
            to_run_config(OmegaConf.merge(OmegaConf.create(state["config"]), {"device": "cpu"}))
        except refusals as error:
            raise CheckpointError(f"{path}: its saved config no longer validates: {one_line(error)}") from None
        raise


def built_policy(run: RunConfig, state: dict, path: Path) -> LoadedPolicy:
    """The algorithm of ``run`` built on an evaluation env (``eval.seed``, one env) with the weights
    of checkpoint ``state`` (loaded from ``path``)."""
    from uam_torchrl.algorithms import build_algorithm
    from uam_torchrl.env import UAMEnv
    from uam_torchrl.env.config import keys_as_typed

    with keys_as_typed("env"):  # the env's checks against its map, named as evaluate's overrides are
        env = UAMEnv(run.env, num_envs=1, device=run.device, seed=run.eval.seed)
    algo = build_algorithm(run, env)
    mismatches = (RuntimeError, KeyError, ValueError, TypeError)  # torch's size and key mismatches
    critic_loaded = True
    try:
        algo.load_state_dict(state["algo"])
    except mismatches as error:
        try:  # on another map (a cities-trained policy on one map file) the critic's input has another size
            algo.load_policy_state(state["algo"])
            critic_loaded = False
        except mismatches:
            reason = (str(error).strip().splitlines() or [type(error).__name__])[0]
            raise CheckpointError(
                f"{path}: its 'algo' weights do not fit the networks its config builds ({reason})"
            ) from None
    return LoadedPolicy(run=run, algo=algo, state=state, path=Path(path), env=env, critic_loaded=critic_loaded)

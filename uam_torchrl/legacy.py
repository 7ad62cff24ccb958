"""Configs and command lines from before the trainer / actor / critic groups (one flat ``algo``
node of ~26 keys) read as the runs they were, so old run directories resume and evaluate, and old
command lines (``algo.lr_actor=3e-4``) keep working. Torch-free: the report uses it.

One table says where each old key went; nothing else knows the old layout.
"""

from __future__ import annotations

import sys

# The trainer each old preset used (its actor and critic were saved beside its name).
OLD_TRAINERS = {
    "commnet_ctde": "td_ac",
    "hybrid": "td_ac",
    "dnn": "td_ac",
    "iac": "td_ac",
    "commnet_mappo": "ppo",
    "hybrid_mappo": "ppo",
    "dnn_mappo": "ppo",
    "commnet_ippo": "ppo",
    "dqn": "dqn",
    "monte_carlo": "none",
    "greedy": "none",
}
# Old algo.<key> -> its group and key now; every other old key (gamma, lr_actor, replay, …) is trainer.<key>.
MOVED = {
    "hidden": ("actor", "hidden"),
    "comm_steps": ("actor", "comm_steps"),  # the MLP actor: actor.depth = comm_steps + 1
    "comm_range_m": ("actor", "comm_range_m"),
    "critic_hidden": ("critic", "hidden"),
}
OLD_ACTORS = {"q_network": "mlp"}  # DQN's per-agent Q-networks: the MLP actor, parameters not shared


def is_legacy(config: dict) -> bool:
    algo = config.get("algo")
    return isinstance(algo, dict) and set(algo) - {"name"} != set() and "trainer" not in config


def upgrade_config(config: dict) -> dict:
    """``config`` (a plain mapping) in today's layout: unchanged unless it is an old one. An old
    config was saved with every key, so each value is carried over explicitly."""
    if not is_legacy(config):
        return config
    from uam_torchrl.config import COMPONENTS, component_schema

    config = dict(config)
    old = dict(config["algo"])
    name = old.pop("name")
    if name not in OLD_TRAINERS:
        raise ValueError(f"algo.name = {name!r} in an old config is not allowed; expected one of {tuple(OLD_TRAINERS)}")
    trainer_name = OLD_TRAINERS[name]
    actor_name = OLD_ACTORS.get(old.get("actor", "commnet"), old.get("actor", "commnet"))
    critic_name = old.get("critic", "centralized")
    trainer = {"name": trainer_name}
    fields = component_schema("trainer", trainer_name).__dataclass_fields__
    for key, value in old.items():
        if key in fields and key != "name":
            trainer[key] = value
    if trainer_name == "td_ac" and trainer.get("replay") and trainer.get("updates_per_episode") is None:
        raise ValueError(
            "an old config with algo.replay = true and algo.updates_per_episode = null (updates_per_batch "
            "steps from the replay) has no counterpart now; set algo.updates_per_episode in it"
        )
    parts = {"trainer": trainer, "actor": {"name": actor_name}, "critic": {"name": critic_name}}
    for old_key, (group, key) in MOVED.items():
        if old_key in old and key in COMPONENTS[group][parts[group]["name"]].__dataclass_fields__:
            parts[group][key] = old[old_key]
    if actor_name == "mlp":
        parts["actor"]["depth"] = old.get("comm_steps", 2) + 1
        parts["actor"]["share_params"] = old.get("actor") != "q_network"
    config.update(algo={"name": name}, **parts)
    return config


def upgrade_overrides(argv: list[str], *, warn=sys.stderr) -> list[str]:
    """Command-line overrides with each old ``algo.<key>=value`` rewritten to its new place (a note
    on ``warn`` says so); everything else unchanged."""
    from uam_torchrl.config import LEARNER_KEYS

    upgraded = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        prefix = key[: len(key) - len(key.lstrip("+~"))]
        bare = key.lstrip("+~")
        if not sep or not bare.startswith("algo.") or bare == "algo.name":
            upgraded.append(arg)
            continue
        old = bare.removeprefix("algo.")
        if old in ("actor", "critic"):
            new = [f"{old}={OLD_ACTORS.get(value, value)}"]
            if value == "q_network":
                new.append("actor.share_params=false")
        elif old in MOVED:
            group, field = MOVED[old]
            new = [f"{prefix}{group}.{field}={value}"]
        elif old in LEARNER_KEYS:
            new = [f"{prefix}trainer.{old}={value}"]
        else:
            upgraded.append(arg)  # not an old key either: composition names it
            continue
        if warn is not None:
            print(f"note: {arg} is now {' '.join(new)}", file=warn)
        upgraded.extend(new)
    return upgraded

"""What an agent and the critic see: the observation and state vectors (docs/environment.md §6),
the info counters, the ranges every field can take, and the TensorDict a step or reset returns.
Functions of a UAMEnv's current state (``env``); it calls them at the end of each step and reset."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

GROUP = "agents"


def field_bounds(env: EnvBase) -> dict[str, tuple[float, float]]:
    """The range every entry of an observation or state field can take, by field name.

    Aircraft stay inside [-Γ, Γ]² (moves that would leave are masked) at altitude 0 or the cruise
    altitude, and pads lie inside the area, so no 3-D distance exceeds the box's diagonal. In POMDP a
    distance beyond D_th reads −1. An aircraft delivers at most one full cabin per step.
    """
    cfg = env.config
    farthest = math.sqrt(8.0 + (cfg.aircraft.cruise_altitude_m / env.half_width_m) ** 2)
    if cfg.obs_mode == "pomdp":
        seen = (-1.0, min(farthest, cfg.observation_range_m / env.half_width_m))
    else:
        seen = (0.0, farthest)
    hidden = cfg.obs_mode == "pomdp" or cfg.observation.nearest_vertiports is not None
    padded = (-1.0, seen[1])  # k nearest: −1 where there are fewer than k
    unit, share = (0.0, 1.0), (0.0, 1.0)
    nearest = cfg.observation
    return {
        "aircraft_distance": seen if nearest.nearest_aircraft is None else padded,
        "vertiport_distance": seen if nearest.nearest_vertiports is None else padded,
        "seat_destination": unit,
        "energy": share,
        "airborne": unit,
        "time_left": share,
        "pad_queue": share,
        "vertiport_queue": (-1.0 if hidden else 0.0, 1.0),
        "services": (0.0, float(env.num_steps)),
        "visited": unit,
        "seat_distance": (-1.0, farthest),
        "lost": unit,
        "queue_length": share,
    }


def layout_bounds(env: EnvBase, layout) -> tuple[torch.Tensor, torch.Tensor]:
    bounds = field_bounds(env)
    low, high = torch.empty(layout.size), torch.empty(layout.size)
    for field in layout.fields:
        if field.name == "position":  # x/Γ, y/Γ, z/cruise altitude for each aircraft of the field
            low[layout[field.name]] = torch.tensor([-1.0, -1.0, 0.0]).repeat(field.size // 3)
            high[layout[field.name]] = 1.0
        else:
            low[layout[field.name]], high[layout[field.name]] = bounds[field.name]
    # float32 rounding of a distance on the diagonal must not leave the range; on the env's device,
    # beside the observations they bound
    return low.to(env.device), torch.nextafter(high, torch.tensor(math.inf)).to(env.device)


def _within_range(env: EnvBase, distance_m: torch.Tensor) -> torch.Tensor:
    """Which of ``distance_m`` an agent sees: those within D_th in POMDP, all in FOMDP."""
    if env.config.obs_mode == "pomdp":
        return distance_m <= env.config.observation_range_m
    return torch.ones_like(distance_m, dtype=torch.bool)


def _nearest(env: EnvBase, distance_m: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The k smallest of ``distance_m`` that are seen, nearest first, as (distances, indices); +inf
    (index 0) where fewer are seen, and padded to k columns where there are fewer than k."""
    distance_m = distance_m.masked_fill(~_within_range(env, distance_m), math.inf)
    count = min(k, distance_m.shape[-1])
    closest, index = distance_m.topk(count, dim=-1, largest=False, sorted=True)
    if count < k:
        closest = torch.nn.functional.pad(closest, (0, k - count), value=math.inf)
        index = torch.nn.functional.pad(index, (0, k - count), value=0)
    return closest, index


def seen_distances(env: EnvBase, distance_m: torch.Tensor, nearest: int | None) -> torch.Tensor:
    """Distances as observed, /Γ: all of them (beyond D_th −1 in POMDP), or the ``nearest`` k
    (within D_th in POMDP) sorted, padded with −1."""
    scale = env.half_width_m
    if nearest is None:
        if env.config.obs_mode != "pomdp":
            return distance_m / scale
        return (distance_m / scale + 1.0) * _within_range(env, distance_m) - 1.0
    closest, _ = _nearest(env, distance_m, nearest)
    return torch.where(torch.isfinite(closest), closest / scale, -1.0)


def seen_queues(env: EnvBase, vertiport_m: torch.Tensor, queue_share: torch.Tensor) -> torch.Tensor:
    """(B, J, N or k): the queue share of each pad an agent sees, in the order of its
    ``vertiport_distance`` entries; −1 for a pad it does not see (beyond D_th in POMDP) or a padded
    entry. ``env.observation.vertiport_queues`` (docs/environment.md §6)."""
    nearest = env.config.observation.nearest_vertiports
    queues = queue_share[:, None, :].expand_as(vertiport_m)
    if nearest is None:
        within = _within_range(env, vertiport_m)
        return torch.where(within, queues, -1.0)
    closest, index = _nearest(env, vertiport_m, nearest)
    return torch.where(torch.isfinite(closest), queues.gather(-1, index), -1.0)


def shared_features(env: EnvBase) -> dict[str, torch.Tensor]:
    """What both an agent's observation and the critic's state hold, normalised."""
    return {
        "flying": env.pad < 0,
        "time_left": ((env.num_steps - env.t).float() / env.num_steps)[:, None],  # (B, 1)
        "queue_share": env.queues.count.float() / env.queues.capacity,  # (B, N)
        "energy_share": env.energy_kwh / env.config.battery.capacity_kwh,
        "position": env.position_m / env._position_scale,
    }


def agent_observation(env: EnvBase, geometry: dict[str, torch.Tensor], shared: dict[str, torch.Tensor]) -> torch.Tensor:
    """(B, J, F): each agent's own view (Section 4 of docs/environment.md)."""
    cfg = env.config
    b, j, n = env.num_envs, env.num_agents, env.num_vertiports
    flying = shared["flying"]
    aircraft_distance = geometry["aircraft_m"].gather(2, env._others.expand(b, j, j - 1))
    aircraft_seen = seen_distances(env, aircraft_distance, cfg.observation.nearest_aircraft)
    vertiport_seen = seen_distances(env, geometry["vertiport_m"], cfg.observation.nearest_vertiports)
    pad_queue = shared["queue_share"].gather(1, env.pad.clamp_min(0)) * ~flying
    seat_onehot = torch.zeros(b, j, env.num_seats, n, device=env.device).scatter_(
        -1, env.seats.clamp_min(0)[..., None], (env.seats >= 0)[..., None].float()
    )
    parts = [
        shared["position"],
        aircraft_seen,
        vertiport_seen,
        seat_onehot.flatten(2),
        shared["energy_share"][..., None],
        flying[..., None].float(),
        shared["time_left"][:, None].expand(b, j, 1),
        pad_queue[..., None],
    ]
    if cfg.observation.vertiport_queues:
        parts.append(seen_queues(env, geometry["vertiport_m"], shared["queue_share"]))
    return torch.cat(parts, -1)


def global_state(env: EnvBase, geometry: dict[str, torch.Tensor], shared: dict[str, torch.Tensor]) -> torch.Tensor:
    """(B, S): the centralized critic's input, every agent's situation side by side."""
    seat_distance = geometry["seat_m"]
    seat_distance = (seat_distance / env.half_width_m + 1.0) * (seat_distance >= 0) - 1.0  # d / Γ, −1: empty
    return torch.cat(
        [
            env.counters["services"] / env.num_seats,
            env.visited.flatten(1).float(),
            seat_distance.flatten(1),
            shared["position"].flatten(1),
            shared["energy_share"],
            shared["flying"].float(),
            env.lost.float(),
            shared["queue_share"],
            shared["time_left"],
        ],
        -1,
    )


def info(env: EnvBase) -> dict[str, dict[str, torch.Tensor]]:
    """The counters of ("agents", "info") and ("info")."""
    agent_info = dict(env.counters)
    agent_info["energy_kwh"] = env.energy_kwh
    agent_info["vertiport_types"] = env.visited.sum(-1).float()
    agent_info["landings_incl_start"] = env.counters["landings"] + 1.0
    agent_info["vertiport_types_incl_start"] = (env.visited | env.start_visited).sum(-1).float()
    agent_info["position_m"] = env.position_m
    env.episode["passengers_waiting"] = env.queues.count.sum(-1).float()
    env.episode["passengers_aboard"] = (env.seats >= 0).sum((-1, -2)).float()
    # Passengers boarded so far this episode after waiting k steps (k = 0 .. patience): a copy, as
    # the queues update theirs in place.
    waits = env.queues.wait_histogram.clone()
    return {"agent_info": agent_info, "info": {**env.episode, "boarding_waits": waits, **env.vertiport_counters}}


def pack(env: EnvBase, out: dict) -> TensorDictBase:
    """The step's (or reset's) TensorDict from the plain tensors of ``_observation`` (and a reward)."""
    b, j = env.num_envs, env.num_agents
    agents = {
        "observation": out["observation"],
        "action_mask": out["action_mask"],
        "info": TensorDict(out["agent_info"], batch_size=(b, j), device=env.device),
    }
    if "reward" in out:
        agents["reward"] = out["reward"]
    done = out["done"]
    return TensorDict(
        {
            GROUP: TensorDict(agents, batch_size=(b, j), device=env.device),
            "state": out["state"],
            "info": TensorDict(out["info"], batch_size=(b,), device=env.device),
            "done": done,
            "terminated": done,
            "truncated": torch.zeros_like(done),
        },
        batch_size=(b,),
        device=env.device,
    )

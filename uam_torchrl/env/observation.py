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
    bounds = {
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
        "vertiport_position": (-1.0, 1.0),
        "vertiport_present": unit,
    }
    if nearest.frame == "egocentric":  # lengths / D_th; pads charted whatever D_th, aircraft seen within it
        to_range = env.half_width_m / cfg.observation_range_m
        across = 2.0 * to_range  # two points of [-Γ, Γ]² differ by at most 2Γ on an axis
        aircraft = min(farthest * to_range, 1.0) if cfg.obs_mode == "pomdp" else farthest * to_range
        rates_per_min = env.arrivals_per_min if env.cities is None else env.cities.arrivals_per_h / 60.0  # every city's
        bounds.update(
            vertiport_offset=(-across, across),
            vertiport_distance=(-1.0, farthest * to_range),
            vertiport_rate=(0.0, float(rates_per_min.max())),
            destination_offset=(-across, across),
            destination_distance=(-1.0, farthest * to_range),
            aircraft_offset=(-across, across),
            aircraft_distance=(-1.0, aircraft),
        )
    return bounds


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
    if cfg.observation.frame == "egocentric":
        return egocentric_observation(env, geometry, shared)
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


def _padded(values: torch.Tensor, k: int, fill: float) -> torch.Tensor:
    """``values`` (..., count, ...) along dim 2 padded with ``fill`` to k entries."""
    count = values.shape[2]
    if count >= k:
        return values
    shape = list(values.shape)
    shape[2] = k - count
    return torch.cat([values, values.new_full(shape, fill)], 2)


def egocentric_observation(
    env: EnvBase, geometry: dict[str, torch.Tensor], shared: dict[str, torch.Tensor]
) -> torch.Tensor:
    """(B, J, F): each agent's view in its own frame (``observation.frame = "egocentric"``,
    layout.egocentric_layout): pads, seats' destinations and other aircraft as positions relative to
    it, nearest first, lengths / D_th. Pads are charted: the k nearest whatever D_th (a map-order
    learner knows where every pad lies from its weights; this one must be told); their queues and
    the other aircraft only within D_th in POMDP."""
    cfg = env.config
    b, j = env.num_envs, env.num_agents
    k, m = cfg.observation.nearest_vertiports, cfg.observation.nearest_aircraft
    unit_m = cfg.observation_range_m
    xy = env.position_m[..., :2]
    flying = shared["flying"]

    pad_m = geometry["vertiport_m"]  # (B, J, N)
    pad_closest, pad_index = pad_m.topk(min(k, pad_m.shape[-1]), dim=-1, largest=False, sorted=True)
    listed = torch.ones_like(pad_closest, dtype=torch.bool)  # a pad of this city, not padding
    if env.pad_present is not None:  # the pads a smaller city lacks come last: listed as padding
        listed = env.per_pad(env.pad_present, pad_index)
    pad_offset = (env._pad_xy(pad_index) - xy[..., None, :]) / unit_m * listed[..., None]  # (B, J, k', 2)
    parts_pads = [
        _padded(pad_offset, k, 0.0).flatten(2),
        _padded(torch.where(listed, pad_closest / unit_m, -1.0), k, -1.0),
        _padded(env.per_pad(env.arrivals_per_min, pad_index) * listed, k, 0.0),
    ]
    if cfg.observation.vertiport_queues:
        queue = shared["queue_share"][:, None, :].expand_as(pad_m).gather(-1, pad_index)
        seen_queue = _within_range(env, pad_closest) & listed
        parts_pads.append(_padded(torch.where(seen_queue, queue, -1.0), k, -1.0))

    occupied = env.seats >= 0
    destination_xy = env._pad_xy(env.seats.clamp_min(0))  # (B, J, Λ, 2)
    destination_offset = (destination_xy - xy[..., None, :]) / unit_m * occupied[..., None]
    destination_distance = torch.where(occupied, geometry["seat_m"] / unit_m, -1.0)

    others = env._others.expand(b, j, j - 1)
    closest, index = _nearest(env, geometry["aircraft_m"].gather(2, others), m)  # +inf where fewer or unseen
    seen = torch.isfinite(closest)
    other = others.gather(-1, index) if j > 1 else index  # the agent each entry is (padded: any)
    other_position = env.position_m[:, None].expand(b, j, j, 3).gather(2, other[..., None].expand(b, j, m, 3))
    aircraft_offset = (other_position - env.position_m[:, :, None]) / unit_m * seen[..., None]
    aircraft_distance = torch.where(seen, closest / unit_m, -1.0)

    pad_queue = shared["queue_share"].gather(1, env.pad.clamp_min(0)) * ~flying
    return torch.cat(
        [
            shared["energy_share"][..., None],
            flying[..., None].float(),
            shared["time_left"][:, None].expand(b, j, 1),
            pad_queue[..., None],
            *parts_pads,
            destination_offset.flatten(2),
            destination_distance,
            aircraft_offset.flatten(2),
            aircraft_distance,
        ],
        -1,
    )


def seats_taken(env: EnvBase, observation: torch.Tensor) -> torch.Tensor:
    """(..., J) the seats each agent's observation says are taken, in either frame."""
    if env.config.observation.frame == "egocentric":
        return (observation[..., env.obs_layout["destination_distance"]] >= 0).sum(-1).float()
    return observation[..., env.obs_layout["seat_destination"]].sum(-1)


def global_state(env: EnvBase, geometry: dict[str, torch.Tensor], shared: dict[str, torch.Tensor]) -> torch.Tensor:
    """(B, S): the centralized critic's input, every agent's situation side by side."""
    seat_distance = geometry["seat_m"]
    seat_distance = (seat_distance / env.half_width_m + 1.0) * (seat_distance >= 0) - 1.0  # d / Γ, −1: empty
    per_environment_maps = []
    if env.pad_present is not None:  # each environment's city: where its pads lie
        present = env.pad_present[..., None]
        per_environment_maps = [
            (env.vertiport_xy * present / env.half_width_m).flatten(1),
            env.pad_present.float(),
        ]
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
            *per_environment_maps,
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

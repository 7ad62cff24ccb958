"""The simulator's invariants (docs/environment.md, Section 14), as checks on what UAMEnv emits.

Each check returns the names of the invariants that fail (empty: all hold), so a fuzzer can count
violations instead of stopping at the first. Three moments are checked:

- :meth:`InvariantChecker.observation`: any tensordict the env emits (after a reset or a step);
- :meth:`InvariantChecker.transition`: a step's input and its ``"next"`` (same episode);
- :meth:`InvariantChecker.partial_reset`: a reset of some sub-environments, against the tensordict
  it was given (the others must come back unchanged).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from uam_torchrl.env.observation import seats_taken
from uam_torchrl.env.uam_env import AGENT_COUNTERS, AGENT_TOTALS, EPISODE_COUNTERS, EXACT_CDIST, GROUP, UAMEnv

# Counters that only grow within an episode (Section 9).
MONOTONE_EPISODE = ("passengers_arrived", "passengers_lost", "passengers_served")
_SLACK_M = 0.5  # float32 slack at a distance boundary, metres


class InvariantChecker:
    def __init__(self, env: UAMEnv):
        self.env = env
        cfg = env.config
        self.capacity_kwh = cfg.battery.capacity_kwh
        self.initial_kwh = cfg.battery.initial_soc * cfg.battery.capacity_kwh
        self.cruise_m = cfg.aircraft.cruise_altitude_m
        self.seats = cfg.aircraft.seats
        self.queue_limit = cfg.demand.queue_capacity * env.num_vertiports
        self.pomdp = cfg.obs_mode == "pomdp"
        self.lost_allowed = cfg.depletion == "lost"
        self.obs_low, self.obs_high = env.observation_bounds()
        self.state_low, self.state_high = env.state_bounds()
        j = env.num_agents
        self._others = torch.tensor(
            [[k for k in range(j) if k != a] for a in range(j)], dtype=torch.long, device=env.device
        ).reshape(j, max(j - 1, 0))
        self._pads = torch.nn.functional.pad(env.vertiport_xy, (0, 1))

    def observation(self, td: TensorDictBase) -> list[str]:
        env, failed = self.env, []

        def need(ok, name: str) -> None:
            if not bool(torch.as_tensor(ok).all()):
                failed.append(name)

        for key, value in td.items(include_nested=True, leaves_only=True):
            if value.is_floating_point():
                need(torch.isfinite(value), f"finite:{'.'.join(key) if isinstance(key, tuple) else key}")
        obs, state = td[GROUP, "observation"], td["state"]
        need((obs >= self.obs_low) & (obs <= self.obs_high), "observation within observation_bounds()")
        need((state >= self.state_low) & (state <= self.state_high), "state within state_bounds()")
        mask = td[GROUP, "action_mask"]
        need(mask.dtype == torch.bool and mask.any(-1).all(), "every action mask row has a valid action")
        info = td[GROUP, "info"]
        energy = info["energy_kwh"]
        need((energy >= 0) & (energy <= self.capacity_kwh * (1 + 1e-6)), "energy in [0, capacity]")
        position = info["position_m"]
        need(position[..., :2].abs() <= env.half_width_m * (1 + 1e-6), "x, y inside the area")
        need((position[..., 2] == 0) | (position[..., 2] == self.cruise_m), "z is 0 (on a pad) or cruise altitude")
        seats_used = seats_taken(env, obs)
        need(seats_used <= self.seats + 1e-4, "seats used <= seats")
        episode = td["info"]
        need(
            episode["passengers_arrived"]
            == episode["passengers_waiting"]
            + episode["passengers_aboard"]
            + episode["passengers_served"]
            + episode["passengers_lost"],
            "passenger conservation",
        )
        need(episode["passengers_waiting"] <= self.queue_limit, "waiting <= queue capacity x vertiports")
        need(episode["passengers_served"] == info["services"].sum(-1), "served = sum of agents' services")
        need(episode["passengers_aboard"] == seats_used.sum(-1).round(), "aboard = seats used")
        need(info["landings_incl_start"] == info["landings"] + 1, "landings_incl_start = landings + 1")
        n = env.num_vertiports
        need(
            (info["vertiport_types"] >= 0) & (info["vertiport_types"] <= torch.clamp(info["landings"], max=n)),
            "0 <= vertiport_types <= min(landings, N)",
        )
        need(
            (info["vertiport_types_incl_start"] >= 1)
            & (info["vertiport_types_incl_start"] <= n)
            & (info["vertiport_types_incl_start"] <= info["vertiport_types"] + 1),
            "1 <= vertiport_types_incl_start <= min(vertiport_types + 1, N)",
        )
        if not self.lost_allowed:
            need(info["lost"] == 0, "no aircraft lost with depletion = none")
        if env.capacity_on:  # on the env's current state: what this tensordict is, in a step loop
            from uam_torchrl.env.capacity import count_at_pads

            parked = count_at_pads(env.standing() & ~env.emergency_stand, env.pad, env.num_vertiports)
            need(parked <= env.stands, "no vertiport over its stands (emergencies aside)")
            use = env.step_use
            need(
                use["fato"] - use["emergency"] <= env.fatos, "no vertiport over its FATOs in a step (emergencies aside)"
            )
            need(use["charging"] <= env.chargers, "no vertiport over its chargers")
        if env.config.reserve.enabled:
            airborne = position[..., 2] > 0
            need(~airborne | (energy >= env.reserve_kwh - 1e-3), "no aircraft in the air below the energy reserve")
            need(info["reserve_breaches"] == 0, "no reserve breach counted")
        time_left = obs[..., env.obs_layout["time_left"]][..., 0]
        need(time_left == time_left[:, :1], "every agent sees the same time left")
        need(td["done"][:, 0] == (time_left[:, 0] == 0), "done exactly when no time is left")
        need(~td["truncated"], "truncated is always False")
        need(td["terminated"] == td["done"], "terminated = done")
        if env.config.observation.frame == "egocentric":
            failed += self._egocentric(obs, state, position)
            return failed
        failed += self._distances(obs, position)
        if env.config.observation.vertiport_queues:
            failed += self._queues(obs, state)
        return failed

    def _egocentric(self, obs: torch.Tensor, state: torch.Tensor, position: torch.Tensor) -> list[str]:
        """The egocentric entries against the truth: the k nearest pads' distances (charted: whatever
        D_th) and the k nearest aircraft's (within D_th in POMDP), in order, padded with −1, each
        beside an offset of that length; each seen queue a true queue, −1 exactly where unseen."""
        env, failed = self.env, []
        layout, unit_m, d_th = env.obs_layout, env.config.observation_range_m, env.config.observation_range_m
        b, j = position.shape[:2]
        seen_vertiport = obs[..., layout["vertiport_distance"]]
        pads = torch.nn.functional.pad(env.vertiport_xy, (0, 1))  # (N, 3), or (B, N, 3): each its city's
        pads = pads if env.pad_present is None else pads[:, None]
        true_vertiport = torch.linalg.vector_norm(position[..., None, :] - pads, dim=-1)
        if env.pad_present is not None:  # a pad the city lacks is never listed
            true_vertiport = true_vertiport.masked_fill(~env.pad_present[:, None], math.inf)
        k = seen_vertiport.shape[-1]
        ordered = torch.nn.functional.pad(true_vertiport.sort(-1).values, (0, k), value=math.inf)[..., :k]
        expected = torch.where(torch.isfinite(ordered), ordered / unit_m, torch.full_like(ordered, -1.0))
        if not torch.allclose(seen_vertiport, expected, atol=1e-4):
            failed.append("vertiport_distance: the k nearest pads' distances / D_th in order, then -1")
        offset = obs[..., layout["vertiport_offset"]].unflatten(-1, (k, 2))
        altitude = position[..., None, 2:] / unit_m
        length = torch.linalg.vector_norm(torch.cat([offset, altitude.expand(b, j, k, 1)], -1), dim=-1)
        flat = torch.linalg.vector_norm(offset, dim=-1)
        padded_ok = bool((flat[seen_vertiport < 0] == 0).all())
        if not padded_ok or not torch.allclose(
            torch.where(seen_vertiport >= 0, length, -1.0), seen_vertiport, atol=1e-4
        ):
            failed.append("vertiport_offset: each pad's offset as long as its distance, 0 where there is none")

        seats = env.num_seats
        seen_destination = obs[..., layout["destination_distance"]]
        true_destination = state[:, env.state_layout["seat_distance"]].view(b, j, seats)
        expected = torch.where(true_destination >= 0, true_destination * env.half_width_m / unit_m, -1.0)
        offset = obs[..., layout["destination_offset"]].unflatten(-1, (seats, 2))
        length = torch.linalg.vector_norm(torch.cat([offset, altitude.expand(b, j, seats, 1)], -1), dim=-1)
        padded_ok = bool((torch.linalg.vector_norm(offset, dim=-1)[seen_destination < 0] == 0).all())
        if (
            not padded_ok
            or not torch.allclose(seen_destination, expected, atol=1e-4)
            or not torch.allclose(torch.where(seen_destination >= 0, length, -1.0), seen_destination, atol=1e-4)
        ):
            failed.append("destination_offset: each seat's destination (the state's), 0 and -1 for an empty seat")

        true_aircraft = torch.cdist(position, position, compute_mode=EXACT_CDIST)
        true_aircraft = true_aircraft.gather(2, self._others.expand(b, -1, -1))
        seen_aircraft = obs[..., layout["aircraft_distance"]]
        m = seen_aircraft.shape[-1]
        visible = true_aircraft.masked_fill(true_aircraft > d_th, math.inf) if self.pomdp else true_aircraft
        ordered = torch.nn.functional.pad(visible.sort(-1).values, (0, m), value=math.inf)[..., :m]
        expected = torch.where(torch.isfinite(ordered), ordered / unit_m, torch.full_like(ordered, -1.0))
        clear = ~((true_aircraft - d_th).abs() < _SLACK_M).any(-1) if self.pomdp else torch.ones(b, j, dtype=torch.bool)
        if not torch.allclose(seen_aircraft[clear], expected[clear], atol=1e-4):
            failed.append("aircraft_distance: the k nearest aircraft (within D_th in POMDP) / D_th in order, then -1")
        length = torch.linalg.vector_norm(obs[..., layout["aircraft_offset"]].unflatten(-1, (m, 3)), dim=-1)
        padded_ok = bool((length[seen_aircraft < 0] == 0).all())
        if not padded_ok or not torch.allclose(torch.where(seen_aircraft >= 0, length, -1.0), seen_aircraft, atol=1e-4):
            failed.append("aircraft_offset: each aircraft's offset as long as its distance, 0 where there is none")

        if env.config.observation.vertiport_queues:
            seen = obs[..., layout["vertiport_queue"]]
            true = state[:, None, env.state_layout["queue_length"]].expand(b, j, -1)
            hidden = (seen_vertiport < 0) | (self.pomdp & (seen_vertiport * unit_m > d_th))
            near_edge = self.pomdp & ((seen_vertiport * unit_m - d_th).abs() < _SLACK_M)
            matches = (seen[..., :, None] == true[..., None, :]).any(-1)
            if not (((seen == -1.0) == hidden) | near_edge).all() or not (matches | hidden).all():
                failed.append("vertiport_queue: a true queue of each seen pad, -1 exactly where unseen")
        return failed

    def _queues(self, obs: torch.Tensor, state: torch.Tensor) -> list[str]:
        """Each observed pad queue is the true queue of the pad whose distance sits at the same place
        (the state's queue_length), −1 exactly where that distance reads −1."""
        env = self.env
        seen = obs[..., env.obs_layout["vertiport_queue"]]
        distance = obs[..., env.obs_layout["vertiport_distance"]]
        true = state[:, None, env.state_layout["queue_length"]].expand(*distance.shape[:2], -1)
        if env.config.observation.nearest_vertiports is None:
            ok = torch.where(distance >= 0, seen == true, seen == -1.0).all()
        else:  # which pad an entry is follows from the distance it sits beside; a match suffices
            hidden = distance < 0
            matches = (seen[..., :, None] == true[..., None, :]).any(-1)
            ok = ((seen == -1.0) == hidden).all() and (matches | hidden).all()
        return [] if bool(ok) else ["vertiport_queue: the true queue of each seen pad, -1 where its distance is -1"]

    def _distances(self, obs: torch.Tensor, position: torch.Tensor) -> list[str]:
        """Each observed distance against the true one: in POMDP −1 exactly beyond D_th; with the k
        nearest, the k smallest true distances (within D_th in POMDP) in order, then −1."""
        env, failed = self.env, []
        d_th, scale = env.config.observation_range_m, env.half_width_m
        b, j = position.shape[:2]
        true_aircraft = torch.cdist(position, position, compute_mode=EXACT_CDIST)
        true_aircraft = true_aircraft.gather(2, self._others.expand(b, -1, -1))
        true_vertiport = torch.linalg.vector_norm(position[..., None, :] - self._pads, dim=-1)
        nearest = env.config.observation
        for name, true, k in (
            ("aircraft_distance", true_aircraft, nearest.nearest_aircraft),
            ("vertiport_distance", true_vertiport, nearest.nearest_vertiports),
        ):
            seen = obs[..., env.obs_layout[name]]
            if k is None:
                if not self.pomdp:
                    ok = torch.allclose(seen, true / scale, atol=1e-4)
                else:
                    beyond, within = true > d_th + _SLACK_M, true < d_th - _SLACK_M
                    ok = bool(
                        (seen[beyond] == -1.0).all()
                        and (seen[within] >= 0).all()
                        and torch.allclose(seen[within], true[within] / scale, atol=1e-4)
                    )
                if not ok:
                    failed.append(f"{name}: the true distance, -1 exactly beyond D_th in POMDP")
                continue
            visible = true.masked_fill(true > d_th, math.inf) if self.pomdp else true
            ordered = torch.nn.functional.pad(visible.sort(-1).values, (0, k), value=math.inf)[..., :k]
            expected = torch.where(torch.isfinite(ordered), ordered / scale, torch.full_like(ordered, -1.0))
            clear = ~((true - d_th).abs() < _SLACK_M).any(-1) if self.pomdp else torch.ones(b, j, dtype=torch.bool)
            if not torch.allclose(seen[clear], expected[clear], atol=1e-4):
                failed.append(f"{name}: the {k} nearest (within D_th in POMDP) in order, then -1")
        return failed

    def transition(self, before: TensorDictBase, after: TensorDictBase) -> list[str]:
        """``before``: the step's input; ``after``: its ``"next"``."""
        env, failed = self.env, self.observation(after)

        def need(ok, name: str) -> None:
            if not bool(torch.as_tensor(ok).all()):
                failed.append(name)

        for name in AGENT_TOTALS:
            need(after[GROUP, "info", name] >= before[GROUP, "info", name], f"{name} never decreases in an episode")
        for name in MONOTONE_EPISODE:
            need(after["info", name] >= before["info", name], f"{name} never decreases in an episode")
        slot = env.obs_layout["time_left"]
        step = before[GROUP, "observation"][..., slot] - after[GROUP, "observation"][..., slot]
        need((step - 1.0 / env.num_steps).abs() < 1e-5, "time left falls by 1/T a step")
        reward = after[GROUP, "reward"]
        need(reward.shape == (*after.batch_size, env.num_agents, 1), "reward shape (B, J, 1)")
        need(torch.isfinite(reward), "reward finite")
        need(
            after["info", "passengers_served"] - before["info", "passengers_served"] <= env.num_agents * self.seats,
            "at most one full cabin per aircraft delivered a step",
        )
        return failed

    def partial_reset(self, given: TensorDictBase, reset: torch.Tensor, out: TensorDictBase) -> list[str]:
        """``given``: the tensordict passed to ``env.reset`` (the last step's output with ``"_reset"``),
        ``reset``: its (B,) mask; ``out``: what reset returned."""
        failed = self.observation(out)

        def need(ok, name: str) -> None:
            if not bool(torch.as_tensor(ok).all()):
                failed.append(name)

        kept = ~reset
        given_keys = set(given.keys(include_nested=True, leaves_only=True))
        for key in out.keys(include_nested=True, leaves_only=True):
            if key in given_keys:
                need(torch.equal(out.get(key)[kept], given.get(key)[kept]), f"a partial reset keeps the others' {key}")
        if reset.any():
            info, episode = out[GROUP, "info"][reset], out["info"][reset]
            for name in AGENT_COUNTERS:
                if name in ("energy_kwh", "landings_incl_start", "vertiport_types_incl_start"):
                    continue
                need(info[name] == 0, f"reset zeroes {name}")
            need(info["landings_incl_start"] == 1, "reset: landings_incl_start = 1")
            need(info["vertiport_types_incl_start"] == 1, "reset: vertiport_types_incl_start = 1")
            need((info["energy_kwh"] - self.initial_kwh).abs() <= 1e-4 * self.capacity_kwh, "reset: battery full")
            need(info["position_m"][..., 2] == 0, "reset: every aircraft on a pad")
            need(episode["passengers_served"] == 0, "reset: nobody served yet")
            need(~out["done"][reset], "reset: not done")
            time_left = out[GROUP, "observation"][reset][..., self.env.obs_layout["time_left"]]
            need(time_left == 1.0, "reset: all the time left")
            for name in EPISODE_COUNTERS:
                need(name in out["info"].keys(), f"reset emits {name}")
        return failed

"""A rule-based dispatcher (beyond the paper): a strong non-learned reference.

Each aircraft, every step, vectorized over environments and agents:
- loaded: fly to the destination most of its passengers share, land there;
- empty: wait where passengers are waiting (they board on the pad), otherwise fly to the nearest
  vertiport with waiting passengers (queue lengths come from the global state);
- charge on the pad while below ``soc_threshold``, and never take off without the energy to reach
  the target (and keep the energy reserve, with ``env.reserve``); low on energy in the air, land
  at the nearest pad; with vertiport capacity, an empty aircraft does not head for a full pad.
It reads the global state, so it is a centralized reference, not a decentralized policy.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule

from uam_torchrl.env import GROUP, Action, UAMEnv

MOVES = slice(Action.EAST, Action.SOUTH_EAST + 1)


class GreedyDispatcher(torch.nn.Module):
    def __init__(self, env: UAMEnv, soc_threshold: float = 0.5):
        super().__init__()
        self.obs_layout, self.state_layout = env.obs_layout, env.state_layout
        self.num_seats, self.num_vertiports = env.num_seats, env.num_vertiports
        self.register_buffer("vertiport_xy", env.vertiport_xy.clone())
        self.register_buffer("moves_m", env.move_table[MOVES].clone())
        self.landing_radius_m = env.config.landing_radius_m
        self.capacity_kwh = env.config.battery.capacity_kwh
        self.soc_threshold = soc_threshold
        self.hover_kwh, self.cruise_kwh, self.step_m = env.hover_step_kwh, env.cruise_step_kwh, env.step_m
        # With an energy reserve (env.reserve) every trip keeps it; 0 without.
        self.reserve_kwh = env.reserve_kwh
        # With vertiport capacity, empty aircraft do not head for a pad whose stands are all taken
        # or that has no FATO (where the env's mask refuses a landing).
        self.register_buffer("stands", env.stands.clone() if env.capacity_on else None)
        self.register_buffer("no_fato", env.fatos == 0 if env.capacity_on else None)

    detour_margin = 1.2  # moves on the 8-direction lattice per straight-line step, with slack

    def _trip_kwh(self, distance_m: torch.Tensor) -> torch.Tensor:
        """Energy to climb, cover ``distance_m`` (with the lattice's detour margin) and land, plus the reserve."""
        moves = (distance_m - self.landing_radius_m).clamp_min(0) / self.step_m * self.detour_margin + 1
        return 2 * self.hover_kwh + moves * self.cruise_kwh + self.reserve_kwh

    def forward(self, observation, state, mask, position_m):
        queue = state[..., self.state_layout["queue_length"]].unsqueeze(-2).expand(*mask.shape[:-1], -1)
        if self.stands is not None:  # the global state says where every aircraft stands
            xy = position_m[..., :2]
            parked = position_m[..., 2] == 0
            at = (xy[..., None, :] - self.vertiport_xy).norm(dim=-1).argmin(-1)  # (..., J)
            onehot = torch.nn.functional.one_hot(at, self.num_vertiports) * parked[..., None]
            full = (onehot.sum(-2) >= self.stands) | self.no_fato  # (..., N)
            queue = queue * ~(full.unsqueeze(-2) & (onehot == 0))  # a full pad is no target, but where it stands
        return self.dispatch(observation, mask, position_m[..., :2], queue)

    def dispatch(self, observation, mask, xy, queue):
        """The actions (..., J) from the observation and mask, each aircraft's position ``xy``
        (..., J, 2) and the queue it knows of at each vertiport ``queue`` (..., J, N; 0: none or unknown)."""
        seats = observation[..., self.obs_layout["seat_destination"]].unflatten(
            -1, (self.num_seats, self.num_vertiports)
        )
        aboard_by_destination = seats.sum(-2)  # (B, J, N)
        loaded = aboard_by_destination.sum(-1) > 0
        energy_kwh = observation[..., self.obs_layout["energy"]][..., 0] * self.capacity_kwh
        airborne = observation[..., self.obs_layout["airborne"]][..., 0] > 0
        distance_m = (xy[..., None, :] - self.vertiport_xy).norm(dim=-1)  # (B, J, N)
        # Targets: where the passengers aboard go; else the nearest pad with a queue; else the nearest pad.
        far = 1e12
        nearest = distance_m.argmin(-1)
        nearest_queue = (distance_m + far * (queue <= 0)).argmin(-1)
        any_queue = (queue > 0).any(-1)
        empty_target = torch.where(any_queue, nearest_queue, nearest)
        target = torch.where(loaded, aboard_by_destination.argmax(-1), empty_target)
        target_m = distance_m.gather(-1, target[..., None])[..., 0]
        low = energy_kwh < self._trip_kwh(target_m)
        target = torch.where(airborne & low, nearest, target)  # low in the air: land at the nearest pad
        goal = self.vertiport_xy[target]

        after = xy[..., None, :] + self.moves_m  # (B, J, 8, 2)
        move_distance = (after - goal[..., None, :]).norm(dim=-1) + far * ~mask[..., MOVES]
        at_goal = (xy - goal).norm(dim=-1) <= self.landing_radius_m
        full = aboard_by_destination.sum(-1) >= self.num_seats
        return self._act(observation, mask, move_distance, at_goal, loaded, full, any_queue, target_m, low)

    def _act(self, observation, mask, move_distance, at_goal, loaded, full, any_queue, target_m, low):
        """The action from the choices made: in the air the move that brings it closest to the goal
        (``move_distance`` (..., J, 8), masked moves far), or LAND there; on a pad wait while
        passengers board here or the battery is low, else take off for the target."""
        airborne = observation[..., self.obs_layout["airborne"]][..., 0] > 0
        energy_kwh = observation[..., self.obs_layout["energy"]][..., 0] * self.capacity_kwh
        action = move_distance.argmin(-1) + Action.EAST
        action = torch.where(at_goal & mask[..., Action.LAND], Action.LAND, action)
        action = torch.where(mask[..., MOVES].any(-1) | (at_goal & mask[..., Action.LAND]), action, Action.HOLD)

        here_queue = observation[..., self.obs_layout["pad_queue"]][..., 0] > 0
        charge = energy_kwh < self.soc_threshold * self.capacity_kwh
        wants_to_leave = (loaded & (full | ~here_queue)) | (~loaded & ~here_queue & any_queue & (target_m > 0))
        leave = ~airborne & wants_to_leave & ~charge & ~low & mask[..., Action.TAKE_OFF]
        action = torch.where(airborne, action, torch.where(leave, Action.TAKE_OFF, Action.HOLD))
        # Where its choice is masked (the one allowed action of an aircraft diverted on its reserve),
        # the first allowed action: what the env would carry out. Without a reserve it never is.
        allowed = mask.gather(-1, action[..., None])[..., 0]
        return torch.where(allowed, action, mask.float().argmax(-1))


def greedy_policy(actor, env: UAMEnv) -> TensorDictModule:
    """The dispatcher as a policy (the actor ``greedy``'s builder); on the egocentric observation,
    EgocentricGlobalGreedyDispatcher."""
    egocentric = env.config.observation.frame == "egocentric"
    if egocentric and env.capacity_on:
        raise ValueError(
            "actor greedy on env.observation.frame=egocentric does not carry vertiport capacity's stands; "
            "expected env.capacity.fatos, .stands and .chargers null, or observation.frame=map"
        )
    dispatcher = EgocentricGlobalGreedyDispatcher if egocentric else GreedyDispatcher
    return TensorDictModule(
        dispatcher(env, soc_threshold=actor.soc_threshold),
        in_keys=[(GROUP, "observation"), "state", (GROUP, "action_mask"), (GROUP, "info", "position_m")],
        out_keys=[env.action_key],
    )


class LocalGreedyDispatcher(GreedyDispatcher):
    """Greedy's rules on what an actor's observation holds (``algo=greedy_local``): the reference a
    learner must beat with the same information. Its own position, energy, seats and flight phase,
    the queue of the pad it stands on and, with ``env.observation.vertiport_queues``, the queue of
    every pad it sees (in POMDP those within D_th). Where each vertiport lies is fixed knowledge of
    the map, which the learners hold in their weights; no other aircraft's state, no global queue.
    """

    def __init__(self, env: UAMEnv, soc_threshold: float = 0.5):
        super().__init__(env, soc_threshold)
        if env.config.observation.nearest_vertiports is not None:
            raise ValueError(
                f"actor greedy_local needs every pad in the observation (env.observation.nearest_vertiports = "
                f"{env.config.observation.nearest_vertiports!r} hides which pad a queue belongs to); expected null"
            )
        self.half_width_m = env.half_width_m
        self.seen_queues = self.obs_layout.slices.get("vertiport_queue")

    def forward(self, observation, mask):
        xy = observation[..., self.obs_layout["position"]][..., :2] * self.half_width_m
        airborne = observation[..., self.obs_layout["airborne"]] > 0  # (B, J, 1)
        pad = (xy[..., None, :] - self.vertiport_xy).norm(dim=-1).argmin(-1, keepdim=True)  # (B, J, 1)
        # On a pad it stands at the pad's point; snapping undoes the observation's float rounding.
        xy = torch.where(airborne, xy, self.vertiport_xy[pad[..., 0]])
        here = observation[..., self.obs_layout["pad_queue"]] * ~airborne
        queue = torch.zeros(*xy.shape[:-1], self.num_vertiports, device=xy.device).scatter(-1, pad, here)
        if self.seen_queues is not None:
            queue = torch.maximum(queue, observation[..., self.seen_queues].clamp_min(0))  # -1: not seen
        return self.dispatch(observation, mask, xy, queue)


class EgocentricGreedyDispatcher(GreedyDispatcher):
    """greedy_local's rules on the egocentric observation (``env.observation.frame=egocentric``),
    which names no pad by index: the candidate pads are the k nearest it is told of, a loaded
    aircraft heads for the destination most of its seats share (the nearest of a tie: no pad order
    to break it by), an empty one for the nearest pad with a known queue, else the nearest pad. It
    needs no map, so it dispatches on any city the observation comes from."""

    def __init__(self, env: UAMEnv, soc_threshold: float = 0.5):
        super().__init__(env, soc_threshold)
        self.unit_m = env.config.observation_range_m
        self.half_width_m = env.half_width_m
        self.num_pads_seen = env.config.observation.nearest_vertiports
        self.seen_queues = self.obs_layout.slices.get("vertiport_queue")

    def forward(self, observation, mask):
        layout = self.obs_layout
        pad_offset_m = observation[..., layout["vertiport_offset"]].unflatten(-1, (self.num_pads_seen, 2)) * self.unit_m
        present = observation[..., layout["vertiport_distance"]] >= 0
        airborne = observation[..., layout["airborne"]][..., 0] > 0
        queue = torch.zeros_like(present, dtype=pad_offset_m.dtype)
        if self.seen_queues is not None:
            queue = observation[..., self.seen_queues].clamp_min(0)  # -1: not seen
        here = observation[..., layout["pad_queue"]][..., 0] * ~airborne  # on a pad, the nearest entry is its own
        queue = torch.cat([torch.maximum(queue[..., :1], here[..., None]), queue[..., 1:]], -1) * present
        return self.dispatch_relative(observation, mask, pad_offset_m, present, queue)

    def dispatch_relative(self, observation, mask, pad_offset_m, present, queue):
        """The actions (..., J) from the egocentric observation and mask, and the candidate pads:
        ``pad_offset_m`` (..., J, K, 2) where each lies from the aircraft, ``present`` (..., J, K)
        which are pads at all, ``queue`` (..., J, K) the queue it knows of there (0: none or unknown)."""
        layout, far = self.obs_layout, 1e12
        pad_m = pad_offset_m.norm(dim=-1) + far * ~present  # horizontal, (..., J, K)
        airborne = observation[..., layout["airborne"]][..., 0] > 0
        seat_offset_m = observation[..., layout["destination_offset"]].unflatten(-1, (self.num_seats, 2)) * self.unit_m
        occupied = observation[..., layout["destination_distance"]] >= 0
        # Seats bound for one pad share its offset (to float rounding): count each seat's fellow travellers.
        same = (seat_offset_m[..., :, None, :] - seat_offset_m[..., None, :, :]).norm(dim=-1) < 1.0
        fellows = (same & occupied[..., None, :] & occupied[..., :, None]).sum(-1)  # (..., J, Λ)
        seat_m = seat_offset_m.norm(dim=-1)
        chosen_seat = (fellows * 1e7 - seat_m).argmax(-1)  # most fellows, then the nearest (empty: 0 fellows)
        loaded = occupied.any(-1)

        nearest = pad_m.argmin(-1)
        nearest_queue = (pad_m + far * (queue <= 0)).argmin(-1)
        any_queue = (queue > 0).any(-1)
        empty_target = torch.where(any_queue, nearest_queue, nearest)

        def pick(offsets_m, index):  # (..., J, 2): the offset of entry ``index`` of each agent's list
            return offsets_m.gather(-2, index[..., None, None].expand(*index.shape, 1, 2))[..., 0, :]

        goal_m = torch.where(loaded[..., None], pick(seat_offset_m, chosen_seat), pick(pad_offset_m, empty_target))
        target_m = goal_m.norm(dim=-1)
        energy_kwh = observation[..., layout["energy"]][..., 0] * self.capacity_kwh
        low = energy_kwh < self._trip_kwh(target_m)
        goal_m = torch.where((airborne & low)[..., None], pick(pad_offset_m, nearest), goal_m)

        move_distance = (self.moves_m - goal_m[..., None, :]).norm(dim=-1) + far * ~mask[..., MOVES]
        at_goal = goal_m.norm(dim=-1) <= self.landing_radius_m
        full = occupied.sum(-1) >= self.num_seats
        return self._act(observation, mask, move_distance, at_goal, loaded, full, any_queue, target_m, low)


class EgocentricGlobalGreedyDispatcher(EgocentricGreedyDispatcher):
    """greedy's rules on the egocentric observation (``algo=greedy`` with
    ``env.observation.frame=egocentric``): every pad and its queue from the global state, the seats
    from the observation. With a city per environment (EnvConfig.cities) the state also says where
    each environment's pads lie; on one map they are the map's. A centralized reference, as greedy is."""

    def forward(self, observation, state, mask, position_m):
        layout, n = self.state_layout, self.num_vertiports
        agents = mask.shape[:-1]
        if "vertiport_position" in layout.slices:
            pads_xy_m = state[..., layout["vertiport_position"]].unflatten(-1, (n, 2)) * self.half_width_m
            present = (state[..., layout["vertiport_present"]] > 0).unsqueeze(-2).expand(*agents, n)
        else:
            pads_xy_m = self.vertiport_xy.expand(*agents[:-1], n, 2)
            present = torch.ones(*agents, n, dtype=torch.bool, device=mask.device)
        pad_offset_m = pads_xy_m.unsqueeze(-3) - position_m[..., :2].unsqueeze(-2)  # (B, J, N, 2)
        queue = state[..., layout["queue_length"]].unsqueeze(-2) * present
        return self.dispatch_relative(observation, mask, pad_offset_m, present, queue)


def greedy_local_policy(actor, env: UAMEnv) -> TensorDictModule:
    """The like-for-like dispatcher as a policy (the actor ``greedy_local``'s builder): it reads
    exactly an actor's inputs; on the egocentric observation, EgocentricGreedyDispatcher."""
    egocentric = env.config.observation.frame == "egocentric"
    dispatcher = EgocentricGreedyDispatcher if egocentric else LocalGreedyDispatcher
    return TensorDictModule(
        dispatcher(env, soc_threshold=actor.soc_threshold),
        in_keys=[(GROUP, "observation"), (GROUP, "action_mask")],
        out_keys=[env.action_key],
    )

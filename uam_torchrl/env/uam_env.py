"""The city-wide UAM simulator as a batched TorchRL environment.

All state lives in tensors of shape (num_envs, J, ...) and every step is a fixed sequence of
batched tensor operations: no Python loop runs over environments, agents, passengers or seats.
"""

from __future__ import annotations

import math
import warnings
from typing import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from uam_torchrl.env import capacity, observation, reserve, world
from uam_torchrl.env import compile as step_compile
from uam_torchrl.env.actions import MOVE_DIRECTIONS, NUM_ACTIONS, Action, move_table_m
from uam_torchrl.env.config import EnvConfig, hourly_profile
from uam_torchrl.env.energy import charge_step_kwh, cruise_power_w, energy_kwh, hover_power_w
from uam_torchrl.env.layout import egocentric_layout, observation_layout, state_layout
from uam_torchrl.env.ledger import PassengerLedger
from uam_torchrl.env.map import load_map
from uam_torchrl.env.observation import GROUP
from uam_torchrl.env.passengers import EMPTY_SEAT, PassengerQueues
from uam_torchrl.env.streams import Streams

EXACT_CDIST = "donot_use_mm_for_euclid_dist"
# Action indices as plain ints: torch.compile does not compare tensors with IntEnum members.
_HOLD, _EAST, _SOUTH_EAST, _TAKE_OFF, _LAND = (
    int(a) for a in (Action.HOLD, Action.EAST, Action.SOUTH_EAST, Action.TAKE_OFF, Action.LAND)
)
# Per agent, beyond the paper, 0 unless their rules are on. With an energy reserve
# (EnvConfig.reserve): times an aircraft was diverted to its nearest pad, steps it ended in the air
# below the reserve. With vertiport capacity (EnvConfig.capacity or the map's): landings refused
# for want of a FATO or stand, take-offs that waited for a FATO, steps waiting for a charger, and
# diverted landings let in beyond the pad's stands or FATOs (emergencies).
OPERATIONS_COUNTERS = (
    "diversions",
    "reserve_breaches",
    "landing_refusals",
    "fato_waits",
    "charger_wait_steps",
    "emergency_landings",
)
AGENT_COUNTERS = (
    "services",
    "landings",
    "vertiport_types",
    "energy_kwh",
    "energy_used_kwh",
    "separation_losses",
    "collisions",
    "lost",
    # As the paper counts (its DQN row: agents that never move land 1.000 times on 1.000 types):
    # the pad an aircraft starts the episode on is one landing and one visited vertiport type.
    "landings_incl_start",
    "vertiport_types_incl_start",
    *OPERATIONS_COUNTERS,
)
# Per vertiport and episode, (num_envs, N): aircraft-steps on its stands, aircraft-steps charging
# there, take-offs + landings there (the utilisation metrics.json reports with capacity).
VERTIPORT_COUNTERS = ("stand_occupancy", "charger_occupancy", "fato_operations")
# The agent counters that only grow within an episode (all but the battery's energy), in the order
# the evaluation files list them.
AGENT_TOTALS = (
    "services",
    "landings",
    "vertiport_types",
    "landings_incl_start",
    "vertiport_types_incl_start",
    "energy_used_kwh",
    "separation_losses",
    "collisions",
    "lost",
    *OPERATIONS_COUNTERS,
)
EPISODE_COUNTERS = (
    "passengers_arrived",
    "passengers_waiting",
    "passengers_aboard",
    "passengers_lost",
    "passengers_served",
)


class UAMEnv(EnvBase):
    """J electric air taxis serving Poisson passenger demand between the vertiports of a map.

    Keys (B = num_envs, J agents): ("agents", "observation"|"action_mask"|"action"|"reward"),
    ("agents", "info", counter), "state", ("info", counter), "done"/"terminated"/"truncated".
    See docs/environment.md for every field. ``record_passengers=True``: ``env.ledger`` (a
    PassengerLedger, env/ledger.py) records every passenger's fate; the step then runs eager.
    """

    batch_locked = True

    def __init__(
        self,
        config: EnvConfig | None = None,
        *,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | Sequence[int] | None = None,
        record_passengers: bool = False,
    ):
        if config is None:
            config = EnvConfig()
        if not isinstance(config, EnvConfig):
            raise TypeError(f"config must be an EnvConfig, got {type(config).__name__}")
        config.validate()
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} is not allowed; expected an integer >= 1")
        super().__init__(device=torch.device(device), batch_size=torch.Size([num_envs]))
        self.config = config
        # One map for every environment, or (config.cities) each its own city: the bank ``self.cities``,
        # built in _setup_constants.
        self.cities = None
        self.vertiport_map = None if config.cities.enabled else load_map(config.map_file)
        self.num_envs = num_envs
        self.num_agents = config.num_agents
        self.num_vertiports = None if config.cities.enabled else self.vertiport_map.num_vertiports
        self.num_seats = config.aircraft.seats
        self.num_steps = config.num_steps
        seen = config.observation
        if seen.frame == "egocentric":
            self.obs_layout = egocentric_layout(
                self.num_seats,
                nearest_aircraft=seen.nearest_aircraft,
                nearest_vertiports=seen.nearest_vertiports,
                vertiport_queues=seen.vertiport_queues,
            )
        else:
            self.obs_layout = observation_layout(
                self.num_agents,
                self.num_vertiports,
                self.num_seats,
                nearest_aircraft=seen.nearest_aircraft,
                nearest_vertiports=seen.nearest_vertiports,
                vertiport_queues=seen.vertiport_queues,
            )
        self._setup_constants()
        self.state_layout = state_layout(
            self.num_agents, self.num_vertiports, self.num_seats, per_environment_maps=self.cities is not None
        )
        self._make_specs()
        self._allocate_state()
        # Every passenger by id, with its fate (env/ledger.py); None: nothing recorded, nothing spent.
        self.ledger = None
        if record_passengers:
            self.ledger = PassengerLedger(
                self.queues, self.num_agents, self.num_seats, self.num_steps, clock=lambda: self.t
            )
        # ``seed`` a list: one random stream per seed, each over its block of num_envs / len(seed)
        # sub-environments (the seeds of ``run.py seeds=[...]``; env/streams.py).
        seeds = [seed] if seed is None or isinstance(seed, int) else [int(s) for s in seed]
        self._streams = Streams(num_envs, [0 if s is None else s for s in seeds], self.device)
        # The tensor phases of a step compiled (env.compile; auto: on a CPU from 1 024 environments).
        self.compiled = step_compile.resolve(config.compile, self.device, num_envs)
        if self.ledger is not None:  # the ledger's hooks run in the eager step only
            self.compiled = False
        self.set_seed(seeds[0] if seeds[0] is not None else int(torch.empty((), dtype=torch.int64).random_()))
        if len(seeds) > 1:
            self._streams.manual_seed(seeds)
            self.rng_state_before_last_reset = self._streams.get_state()

    # ------------------------------------------------------------------ set-up
    def _setup_constants(self) -> None:
        cfg, dev = self.config, self.device
        self.step_m = cfg.aircraft.cruise_speed_m_s * cfg.dt_s
        self.half_width_m = cfg.cities.half_width_m if cfg.cities.enabled else self.vertiport_map.area_half_width_m
        self.hover_step_kwh = energy_kwh(hover_power_w(cfg.aircraft), cfg.dt_s)
        self.cruise_step_kwh = energy_kwh(cruise_power_w(cfg.aircraft), cfg.dt_s)

        self._check_landing_radius_within_area()
        self._setup_energy_reserve()
        if not cfg.cities.enabled:
            # route_steps[i][j]: fewest moves from pad i to where LAND lands on pad j (within the landing
            # radius of j, and j the nearest pad: on a map whose discs overlap, not every point of j's disc).
            tables = world.map_tables(self, self.vertiport_map)
            self.route_steps, self.nearest_other_pad = tables.route_steps, tables.nearest_other_pad
            self.takeoff_min_kwh = tables.takeoff_min_kwh
            rates, self.destination_probs = tables.arrivals_per_h, tables.destination_probs
            self.arrivals_per_h = rates
            self.vertiport_xy = torch.tensor(self.vertiport_map.xy_m(), dtype=torch.float32, device=dev)
            self.pad_present = None
        else:  # each environment's city, chosen at reset (_draw_cities); city 0 of the bank until then
            self.cities = world.CityBank(self, cfg.cities)
            self.num_vertiports = n = self.cities.num_vertiports
            b = self.num_envs
            self.city = torch.zeros(b, dtype=torch.long, device=dev)  # each environment's city in the bank
            self._city_episodes = torch.zeros(b, dtype=torch.long, device=dev)  # resets so far: split=eval's turn
            # One uniform pad draw for cities of any size up to the bank's most (4..10 pads: 2 520).
            self._pad_draw_high = n if bool((self.cities.num_pads == n).all()) else math.lcm(*range(1, n + 1))
            rates, self.arrivals_per_h = [0.0] * n, None  # per environment: _fly_cities
            self.destination_probs = torch.eye(n, dtype=torch.float64).roll(1, 1)  # as rates: _fly_cities
        self._setup_capacity()
        self._check_move_within_landing_disc()
        # What a pad's demand looks like, for the egocentric observation (its vertiport_rate).
        self.arrivals_per_min = torch.tensor(rates, dtype=torch.float32, device=dev) / 60.0
        self.initial_queue_steps = round(cfg.demand.initial_queue_s / cfg.dt_s)
        profile = hourly_profile(cfg.demand.profile)
        self._hourly_demand = None if profile is None else torch.tensor(profile, dtype=torch.float32, device=dev)
        self.queues = PassengerQueues(
            self.num_envs,
            torch.tensor(rates, dtype=torch.float32) * cfg.dt_s / 3600.0,
            self.destination_probs,
            cfg.demand.queue_capacity,
            max(1, round(cfg.demand.patience_s / cfg.dt_s)),
            dev,
        )

        if self.cities is not None:
            self._fly_cities()
        self.move_table = move_table_m(self.step_m, device=dev)
        # Agent j's "other aircraft" in agent order, self skipped.
        j = self.num_agents
        self._others = torch.tensor(
            [[k for k in range(j) if k != a] for a in range(j)], dtype=torch.long, device=dev
        ).reshape(j, max(j - 1, 0))
        self._not_self = ~torch.eye(j, dtype=torch.bool, device=dev)
        self._far_m = 1e3 * self.half_width_m  # farther than any two aircraft can be
        self._vertiport_ids = torch.arange(self.num_vertiports, device=dev)
        self._lost_when_empty = cfg.depletion == "lost"
        self._position_scale = torch.tensor(
            [self.half_width_m, self.half_width_m, cfg.aircraft.cruise_altitude_m], device=dev
        )

    def _fly_cities(self) -> None:
        """Every map table from ``self.city``: each environment's pads, take-off minima, rates and
        destinations (per-environment maps, EnvConfig.cities)."""
        bank, city = self.cities, self.city
        self.vertiport_xy = bank.xy_m[city]  # (B, N, 2); a pad a city lacks lies at world.ABSENT_PAD_M
        self.takeoff_min_kwh = bank.takeoff_min_kwh[city]  # (B, N)
        self.pad_present = bank.present[city]  # (B, N)
        self.num_pads = bank.num_pads[city]  # (B,)
        self.arrivals_per_min = bank.arrivals_per_h[city] / 60.0
        self.queues.rate = bank.arrivals_per_h[city] * self.config.dt_s / 3600.0
        self.queues.destination_cdf = bank.destination_cdf[city]  # (B, N, N)

    def _draw_cities(self, mask: torch.Tensor) -> None:
        """The city each environment in ``mask`` flies next: split=train at random from the env's
        stream, split=eval the held-out cities in turn (environment b's r-th episode: city
        (b + r·B) mod M)."""
        count = len(self.cities.seeds)
        if self.config.cities.split == "train":
            drawn = self._streams.randint(count, (self.num_envs,))
        else:
            drawn = (torch.arange(self.num_envs, device=self.device) + self._city_episodes * self.num_envs) % count
            self._city_episodes = self._city_episodes + mask
        self.city = torch.where(mask, drawn, self.city)
        self._fly_cities()

    def map_of(self, index: int = 0):
        """The VertiportMap environment ``index`` flies now (with per-environment maps, its city)."""
        return self.vertiport_map if self.cities is None else self.cities.maps[int(self.city[index])]

    def _pad_xy(self, pad: torch.Tensor) -> torch.Tensor:
        """(B, ...) pad indices -> (B, ..., 2) their positions in each environment's map."""
        if self.cities is None:
            return self.vertiport_xy[pad]
        flat = pad.flatten(1)
        return self.vertiport_xy.gather(1, flat[..., None].expand(*flat.shape, 2)).view(*pad.shape, 2)

    def per_pad(self, table: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
        """(B, ...) pad indices -> the entries of a per-pad ``table``: (N,) one map, (B, N) per environment."""
        if table.dim() == 1:
            return table[pad]
        return table.gather(1, pad.flatten(1)).view_as(pad)

    def _map_name(self) -> str:
        cities = self.config.cities
        return f"env.cities ({cities.split} seeds)" if cities.enabled else self.vertiport_map.source

    def _check_landing_radius_within_area(self) -> None:
        """A landing disc no wider than the area (docs/environment.md §4); checked before the routes,
        whose search such a radius would only slow down."""
        r, half_width_m = self.config.landing_radius_m, self.half_width_m
        if r > half_width_m:
            raise ValueError(
                f"EnvConfig.landing_radius_m = {r!r} is not allowed for map {self._map_name()}: it exceeds "
                f"the area's half-width of {half_width_m:.0f} m, so it no longer limits where an aircraft may land; "
                f"expected at most {half_width_m:.0f} m"
            )

    def _check_move_within_landing_disc(self) -> None:
        """No move longer than a landing disc is wide (docs/environment.md §4). Discs of two pads may
        overlap: LAND takes the nearest pad, and the routes end where it is the destination."""
        r, s = self.config.landing_radius_m, self.step_m
        if s > 2 * r:
            raise ValueError(
                f"EnvConfig.landing_radius_m = {r!r} is not allowed with moves of {s:.0f} m (cruise_speed_m_s × dt_s): "
                f"a move longer than a landing disc is wide ({2 * r:.0f} m) can pass over a pad without ever coming "
                f"within reach of it; expected landing_radius_m >= {s / 2:.0f} m or a shorter dt_s"
            )

    def _setup_energy_reserve(self) -> None:
        """The reserve and, when it is on, the diversion rule (env/reserve.py); what a take-off then
        needs, to fly to the nearest other pad without being diverted on the way, is each map's
        (world.map_tables)."""
        cfg = self.config
        self.reserve_kwh = cfg.reserve.kwh(cfg.battery.capacity_kwh, cruise_power_w(cfg.aircraft))
        if not cfg.reserve.enabled:
            return
        r, s = cfg.landing_radius_m, self.step_m
        gain_m = reserve.diversion_gain_m(r, s)
        if gain_m <= 0:
            raise ValueError(
                f"EnvConfig.reserve is not allowed with landing_radius_m = {r!r} and moves of {s:.0f} m: a move "
                f"toward a pad just beyond the radius may not get closer, so a diverted aircraft could not be "
                f"brought in; expected landing_radius_m > {reserve.min_landing_radius_m(s):.0f} m"
            )
        self.diversion = reserve.Diversion(self.reserve_kwh, self.hover_step_kwh, self.cruise_step_kwh, r, s, gain_m)

    def _setup_capacity(self) -> None:
        """Each pad's FATOs, stands and chargers (the config's, else the map's; J where neither limits
        one, which no step can exceed), and whether any pad has a limit: the rules apply only then."""
        cfg, j = self.config, self.num_agents
        sites = self.vertiport_map.vertiports if self.cities is None else [None] * self.num_vertiports
        limits, self.capacity_on = {}, False
        for name in ("fatos", "stands", "chargers"):
            on_map = [getattr(v, name, None) for v in sites]  # generated cities set none (config.cities refuses any)
            values, limited = capacity.per_pad(getattr(cfg.capacity, name), on_map, j)
            limits[name] = torch.tensor(values, dtype=torch.long, device=self.device)
            self.capacity_on = self.capacity_on or limited
        self.fatos, self.stands, self.chargers = limits["fatos"], limits["stands"], limits["chargers"]
        if self.capacity_on and int(self.stands.clamp_max(j).sum()) < j:
            raise ValueError(
                f"EnvConfig.capacity: {int(self.stands.sum())} stands in all (per pad {self.stands.tolist()}) are "
                f"not allowed for {j} aircraft; expected at least one stand per aircraft"
            )
        self._index_order = capacity.index_order(j, self.device)

    def _diversion(self, nearest_m: torch.Tensor) -> torch.Tensor:
        """(B, J) which airborne aircraft must head for their nearest pad now: after one more free
        step they might not reach it and land with the reserve left; and those diverted before."""
        home_kwh = self.diversion.home_kwh(nearest_m)
        flying = (self.pad < 0) & ~self.lost
        # Once diverted, until it lands: its best moves may gain more than the bound counts on.
        # 1e-4 kWh below the threshold: an exact tie (sums of the same step energies) is no diversion,
        # whatever order a compiled kernel adds them in.
        return flying & (self.diverted | (self.energy_kwh < home_kwh + self.diversion.margin_kwh - 1e-4))

    def _make_specs(self) -> None:
        b, j, a = self.num_envs, self.num_agents, NUM_ACTIONS
        dev = self.device
        agent_info = {name: Unbounded(shape=(b, j), device=dev) for name in AGENT_COUNTERS}
        agent_info["position_m"] = Unbounded(shape=(b, j, 3), device=dev)
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    observation=Unbounded(shape=(b, j, self.obs_layout.size), device=dev),
                    action_mask=Binary(n=a, shape=(b, j, a), dtype=torch.bool, device=dev),
                    info=Composite(agent_info, shape=(b, j), device=dev),
                    shape=(b, j),
                    device=dev,
                ),
                "state": Unbounded(shape=(b, self.state_layout.size), device=dev),
                "info": Composite(
                    {
                        **{name: Unbounded(shape=(b,), device=dev) for name in EPISODE_COUNTERS},
                        "boarding_waits": Unbounded(shape=(b, self.queues.patience_steps + 1), device=dev),
                        **{name: Unbounded(shape=(b, self.num_vertiports), device=dev) for name in VERTIPORT_COUNTERS},
                    },
                    shape=(b,),
                    device=dev,
                ),
            },
            shape=(b,),
            device=dev,
        )
        self.action_spec = Composite(
            {
                GROUP: Composite(
                    action=Categorical(n=a, shape=(b, j), dtype=torch.long, device=dev), shape=(b, j), device=dev
                )
            },
            shape=(b,),
            device=dev,
        )
        self.reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded(shape=(b, j, 1), device=dev), shape=(b, j), device=dev)},
            shape=(b,),
            device=dev,
        )
        self.done_spec = Composite(
            {
                key: Categorical(n=2, shape=(b, 1), dtype=torch.bool, device=dev)
                for key in ("done", "terminated", "truncated")
            },
            shape=(b,),
            device=dev,
        )

    def field_bounds(self) -> dict[str, tuple[float, float]]:
        """The range every entry of an observation or state field can take, by field name
        (uam_torchrl.env.observation.field_bounds)."""
        return observation.field_bounds(self)

    def observation_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high) of one agent's observation vector, each of shape (obs_layout.size,), on the env's device."""
        return observation.layout_bounds(self, self.obs_layout)

    def state_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high) of the global state vector, each of shape (state_layout.size,), on the env's device."""
        return observation.layout_bounds(self, self.state_layout)

    def _allocate_state(self) -> None:
        b, j, n, s, dev = self.num_envs, self.num_agents, self.num_vertiports, self.num_seats, self.device
        f32 = dict(dtype=torch.float32, device=dev)
        self.t = torch.zeros(b, dtype=torch.long, device=dev)
        self.position_m = torch.zeros(b, j, 3, **f32)
        self.pad = torch.zeros(b, j, dtype=torch.long, device=dev)  # vertiport index, -1 airborne
        self.energy_kwh = torch.zeros(b, j, **f32)
        self.seats = torch.full((b, j, s), EMPTY_SEAT, dtype=torch.long, device=dev)
        self.lost = torch.zeros(b, j, dtype=torch.bool, device=dev)
        self.visited = torch.zeros(b, j, n, dtype=torch.bool, device=dev)
        self.start_visited = torch.zeros(b, j, n, dtype=torch.bool, device=dev)
        derived = ("energy_kwh", "vertiport_types", "landings_incl_start", "vertiport_types_incl_start")
        self.counters = {name: torch.zeros(b, j, **f32) for name in AGENT_COUNTERS if name not in derived}
        self.episode = {name: torch.zeros(b, **f32) for name in EPISODE_COUNTERS}
        self.departure_pad = torch.full((b, j), -1, dtype=torch.long, device=dev)  # pad of the last take-off
        self.start_hour = torch.full((b,), float(self.config.demand.start_hour), **f32)  # the clock at t = 0
        self.diverted = torch.zeros(b, j, dtype=torch.bool, device=dev)  # heading for a pad on its reserve
        self.stand_since = torch.zeros(b, j, dtype=torch.long, device=dev)  # step it landed: charger FIFO
        self.emergency_stand = torch.zeros(b, j, dtype=torch.bool, device=dev)  # landed beyond the stands
        self.vertiport_counters = {name: torch.zeros(b, n, **f32) for name in VERTIPORT_COUNTERS}
        # This step's take-offs + landings, emergencies and charging aircraft per pad (the checker's).
        self.step_use = {name: torch.zeros(b, n, **f32) for name in ("fato", "emergency", "charging")}
        self._potential = torch.zeros(b, j, device=dev)  # last step's state terms, for potential shaping
        # Derived from the state above, written with every step's and reset's observation (whose
        # action mask it is) so the next step need not derive them again: which actions the state
        # allows, and each aircraft's nearest pad (where a landing snaps to).
        self.allowed_actions = torch.zeros(b, j, NUM_ACTIONS, dtype=torch.bool, device=dev)
        self.nearest_pad = torch.zeros(b, j, dtype=torch.long, device=dev)

    def _set_seed(self, seed: int | None) -> None:
        """TorchRL's ``set_seed``: every stream from ``seed`` (an env of several seeds: use the
        constructor's ``seed=[...]`` to give each block its own)."""
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_())
        self._streams.manual_seed([seed] * self._streams.count)
        self.rng_state_before_last_reset = self._rng_state()

    @property
    def seed_count(self) -> int:
        """How many seeds' random streams the batch holds (blocks of num_envs / seed_count)."""
        return self._streams.count

    def _rng_state(self):
        states = self._streams.get_state()
        return states[0] if len(states) == 1 else states

    def rng_state(self) -> torch.Tensor | list[torch.Tensor]:
        """The state of the simulator's own random stream (passenger arrivals, start pads), apart from
        torch's global one, or the list of its streams' states for an env of several seeds;
        ``set_rng_state`` restores it. ``rng_state_before_last_reset`` is the state as it was before
        the last reset, which a checkpoint keeps (a resumed collector resets first, and must draw
        what the uninterrupted run drew)."""
        return self._rng_state()

    def set_rng_state(self, state: torch.Tensor | Sequence[torch.Tensor]) -> None:
        self._streams.set_state([state] if isinstance(state, torch.Tensor) else list(state))

    # ------------------------------------------------------------------ reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.rng_state_before_last_reset = self._rng_state()  # for exact resumes (train.py)
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        else:
            mask = reset.reshape(self.num_envs).to(self.device)
            if not bool(mask.all()) and (GROUP, "observation") not in tensordict.keys(True):
                # TorchRL fills the sub-environments not reset from the tensordict passed in.
                raise ValueError(
                    'a partial reset ("_reset" not all True) needs the current tensordict: '
                    'td.set("_reset", mask); td = env.reset(td), where td is the last step\'s output '
                    "(or let env.step_and_maybe_reset(td) reset finished sub-environments)"
                )
        self._reset_state(mask)
        return observation.pack(self, self._observed(self._phase("_restart", mask)))

    def _restart(self, mask: torch.Tensor) -> dict:
        """The output of a reset of the sub-environments in ``mask``, and their reward potential."""
        geometry = self._geometry()
        self._potential = torch.where(mask[:, None], self._state_terms(geometry), self._potential)
        return self._observation(geometry)

    def _reset_state(self, mask: torch.Tensor) -> None:
        # Out of place throughout: earlier tensordicts handed to the user share these tensors.
        b, j, n = self.num_envs, self.num_agents, self.num_vertiports
        m2 = mask[:, None]
        if self.ledger is not None:  # a finished episode stays readable until the next one finishes
            self.ledger.archive(mask & (self.t >= self.num_steps))
        self.t = torch.where(mask, 0, self.t)
        if self.cities is not None:  # each its city first: the pads are its
            self._draw_cities(mask)
            if self.config.initial_pads == "round_robin":
                pads = torch.arange(j, device=self.device) % self.num_pads[:, None]
            else:
                pads = self._streams.randint(self._pad_draw_high, (b, j)) % self.num_pads[:, None]
        elif self.config.initial_pads == "round_robin":
            pads = (torch.arange(j, device=self.device) % n).expand(b, j)
        else:
            pads = self._streams.randint(n, (b, j))
        if self.capacity_on:
            pads = capacity.placed_on_stands(pads, self.stands)
        self.pad = torch.where(m2, pads, self.pad)
        demand = self.config.demand
        if self._hourly_demand is not None and demand.start_hour_max is not None:
            drawn = self._streams.rand_per_env(torch.ones_like(self.t), total=b)
            start_hour = demand.start_hour + (demand.start_hour_max - demand.start_hour) * drawn
            self.start_hour = torch.where(mask, start_hour, self.start_hour)
        start = torch.nn.functional.pad(self._pad_xy(pads), (0, 1))
        self.position_m = torch.where(m2[..., None], start, self.position_m)
        full_kwh = self.config.battery.capacity_kwh * self.config.battery.initial_soc
        self.energy_kwh = torch.where(m2, full_kwh, self.energy_kwh)
        self.seats = torch.where(m2[..., None], EMPTY_SEAT, self.seats)
        self.lost = self.lost & ~m2
        self.diverted = self.diverted & ~m2
        self.stand_since = torch.where(m2, 0, self.stand_since)
        self.emergency_stand = self.emergency_stand & ~m2
        self.vertiport_counters = {k: v.masked_fill(m2, 0.0) for k, v in self.vertiport_counters.items()}
        self.departure_pad = torch.where(m2, -1, self.departure_pad)
        self.visited = self.visited & ~m2[..., None]
        start_onehot = pads[..., None] == self._vertiport_ids
        self.start_visited = torch.where(m2[..., None], start_onehot, self.start_visited)
        self.counters = {k: v.masked_fill(m2, 0.0) for k, v in self.counters.items()}
        self.episode = {k: v.masked_fill(mask, 0.0) for k, v in self.episode.items()}
        if self.ledger is not None:
            self.ledger.begin(mask, self.pad, self.start_hour)
        self.queues.clear(mask)
        # The initial queue is what `initial_queue_s` of ordinary arrivals before t = 0 leave behind.
        for k in range(self.initial_queue_steps):
            stamp = torch.full_like(self.t, k + 1 - self.initial_queue_steps)  # ... -1, 0: no gap before t = 1
            arrived, turned_away = self.queues.arrive(stamp, self._streams, mask, self._demand_scale(stamp))
            self.episode["passengers_arrived"] = self.episode["passengers_arrived"] + arrived
            self.episode["passengers_lost"] = self.episode["passengers_lost"] + turned_away
        self.seats, _ = self.queues.board(self.pad, self.seats, self.standing() & m2, self.t)

    def _demand_scale(self, step: torch.Tensor) -> torch.Tensor | None:
        """(B,) the time of day's multiplier of the arrival rates at ``step`` (its hour of the clock
        started at ``start_hour``); None without a profile (the paper's constant rates)."""
        if self._hourly_demand is None:
            return None
        hour = (self.start_hour + step.float() * (self.config.dt_s / 3600.0)).floor().long() % 24
        return self._hourly_demand[hour]

    def standing(self) -> torch.Tensor:
        """(num_envs, J) bool: the aircraft on a pad (parked, charging or waiting there), not lost."""
        return (self.pad >= 0) & ~self.lost

    # ------------------------------------------------------------------ step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One step of every sub-environment: ``_fly`` (energy, motion, alighting), the passengers'
        arrivals, then ``_finish`` (boarding, safety, counters, reward, observation). What a step
        uses comes from the current state (``allowed_actions`` and ``nearest_pad`` are derived from it
        at the end of the last step or reset) and ``tensordict``: the input's mask narrows what the state
        allows, never widens it."""
        action = self._action_indices(tensordict)
        given_mask = self._given_mask(tensordict)
        finished = self.t >= self.num_steps
        if bool(finished.any()):
            raise RuntimeError(
                f"step() on finished sub-environments {finished.nonzero().flatten().tolist()[:8]}: reset them "
                "first (env.reset(), or env.step_and_maybe_reset(td), which TorchRL's collectors and rollouts use)"
            )
        allowed = self.allowed_actions if given_mask is None else self.allowed_actions & given_mask
        outcome = self._phase("_fly", action, allowed, self.nearest_pad)
        # Passengers: arrive (a data-dependent number of draws: never compiled), give up, board.
        arrived, turned_away = self.queues.arrive(self.t, self._streams, rate_scale=self._demand_scale(self.t))
        outcome.update(arrived=arrived, turned_away=turned_away, gave_up=self.queues.expire())
        return observation.pack(self, self._observed(self._phase("_finish", outcome)))

    def _observed(self, out: dict) -> dict:
        """Keep what the new state allows and its nearest pads (``out``'s mask) for the next step."""
        self.allowed_actions, self.nearest_pad = out["action_mask"], out.pop("nearest_pad")
        return out

    def _phase(self, name: str, *args):
        """The pure-tensor phase ``name`` (a method of this class), compiled when ``self.compiled``.
        A compile that fails warns with torch's reason, and the env goes on eager."""
        method = getattr(type(self), name)
        if self.compiled:
            try:
                return step_compile.compiled(method)(self, *args)
            except step_compile.compile_errors() as err:  # raised before the phase ran: nothing changed
                self.compiled = False
                reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
                warnings.warn(
                    f"env.compile: torch.compile failed ({reason}); the simulator runs its eager step", stacklevel=3
                )
        return method(self, *args)

    def _fly(self, action: torch.Tensor, allowed: torch.Tensor, nearest_pad: torch.Tensor) -> dict[str, torch.Tensor]:
        """Energy, motion, charging and alighting for one step of ``action`` (B, J); advances t.

        An action ``allowed`` forbids (what the state allows, narrowed by the step's input) is
        carried out as HOLD (index 0): masked, not punished; by an aircraft diverted on its energy
        reserve, as its one allowed action. A landing snaps to ``nearest_pad``."""
        valid = allowed.gather(-1, action[..., None]).squeeze(-1)
        asked, action = action, action * valid
        if self.config.reserve.enabled:  # a diverted aircraft flies its one allowed action, whatever it chose
            action = torch.where(self.diverted & ~valid, self.allowed_actions.float().argmax(-1), action)
        emergency = torch.zeros_like(valid)
        if self.capacity_on:
            c, blocked = self.counters, self.capacity_blocked
            c["landing_refusals"] = c["landing_refusals"] + ((asked == _LAND) & ~valid & blocked["land"])
            c["fato_waits"] = c["fato_waits"] + ((asked == _TAKE_OFF) & ~valid & blocked["take_off"])
            action, emergency = self._share_fatos(action, nearest_pad)
        acts, runs_out, stranded = self._spend_energy(action)
        landed = self._move(action, acts, nearest_pad, emergency)
        delivered, first_visit = self._alight(landed)
        self.t = self.t + 1
        return {
            "delivered": delivered,
            "landed": landed,
            "first_visit": first_visit,
            "runs_out": runs_out,
            "stranded": stranded,
        }

    def _share_fatos(self, action: torch.Tensor, nearest_pad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """capacity.share_fatos's rules, counted; returns (the actions carried out, emergencies): a
        refused landing holds in the air (a hover), a refused take-off waits on its stand."""
        parked = capacity.count_at_pads(self.standing(), self.pad, self.num_vertiports)
        limits = {"fatos": self.fatos, "stands": self.stands}
        shared = capacity.share_fatos(
            action, self.pad, nearest_pad, parked, self.diverted, limits, self._index_order, _LAND, _TAKE_OFF
        )
        c = self.counters
        c["landing_refusals"] = c["landing_refusals"] + shared["refused_landing"]
        c["fato_waits"] = c["fato_waits"] + shared["waits"]
        return torch.where(shared["refused_landing"] | shared["waits"], _HOLD, action), shared["emergency"]

    def _spend_energy(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Each aircraft pays its action's energy (or what is left) and charges when it holds on a pad;
        returns (acts: still flying this step, runs_out: emptied this step and lost under
        depletion="lost", stranded: passengers per env aboard those)."""
        # Selections below are written as arithmetic on 0/1 masks: on CPU, torch.where and
        # masked_fill cost several times an elementwise multiply.
        airborne = self.pad < 0
        is_move = (action >= _EAST) & (action <= _SOUTH_EAST)
        hover = (action == _TAKE_OFF) | (action == _LAND) | ((action == _HOLD) & airborne)
        cost_kwh = (is_move * self.cruise_step_kwh + hover * self.hover_step_kwh) * ~self.lost
        empty = cost_kwh > self.energy_kwh + 1e-6
        spent_kwh = cost_kwh + (self.energy_kwh - cost_kwh) * empty
        self.energy_kwh = (self.energy_kwh - spent_kwh).clamp_min(0.0)
        self.counters["energy_used_kwh"] = self.counters["energy_used_kwh"] + spent_kwh
        # depletion = "none": e_j = max(e_j − cost, 0) and the aircraft carries on (the paper's equation).
        runs_out = empty & self._lost_when_empty
        acts = ~self.lost & ~runs_out
        self.lost = self.lost | runs_out
        # Passengers aboard an aircraft that goes down will never be served: they count as lost.
        stranded = ((self.seats >= 0) & runs_out[..., None]).sum((-1, -2))
        if self.ledger is not None and self._lost_when_empty:  # only then can an aircraft go down
            self.ledger.strand(runs_out, self.t + 1)
        self.seats = self.seats - (self.seats - EMPTY_SEAT) * runs_out[..., None]
        charging = acts & (action == _HOLD) & ~airborne
        if self.capacity_on:  # a charger each, first come first served (landing step, then agent index)
            wants = charging & (self.energy_kwh < self.config.battery.capacity_kwh - 1e-6)
            charging = capacity.allocate_chargers(wants, self.pad, self.stand_since, self.chargers, self._index_order)
            self.counters["charger_wait_steps"] = self.counters["charger_wait_steps"] + (wants & ~charging)
            self.step_use["charging"] = capacity.count_at_pads(charging, self.pad, self.num_vertiports).float()
        self.energy_kwh = (
            self.energy_kwh + charge_step_kwh(self.energy_kwh, self.config.battery, self.config.dt_s) * charging
        )
        return acts, runs_out, stranded

    def _move(
        self, action: torch.Tensor, acts: torch.Tensor, nearest_pad: torch.Tensor, emergency: torch.Tensor
    ) -> torch.Tensor:
        """Moves, take-offs and landings of the aircraft that ``acts``; returns who landed (B, J).
        A landing snaps to the nearest pad (it does not move first)."""
        is_move = (action >= _EAST) & (action <= _SOUTH_EAST)
        landed = acts & (action == _LAND)
        took_off = acts & (action == _TAKE_OFF)
        xy = self.position_m[..., :2] + self.move_table[action] * (acts & is_move)[..., None]
        xy = xy + (self._pad_xy(nearest_pad) - xy) * landed[..., None]
        self.departure_pad = torch.where(took_off, self.pad, self.departure_pad)
        self.pad = self.pad + (nearest_pad - self.pad) * landed - (self.pad + 1) * took_off
        flying_after = self.pad < 0
        self.position_m = torch.cat([xy, (flying_after * self.config.aircraft.cruise_altitude_m)[..., None]], -1)
        if self.capacity_on:  # what happened: an aircraft lost in the step neither landed nor took off
            n = self.num_vertiports
            self.stand_since = torch.where(landed, self.t[:, None], self.stand_since)
            self.emergency_stand = (self.emergency_stand & ~took_off) | (landed & emergency)
            self.counters["emergency_landings"] = self.counters["emergency_landings"] + (landed & emergency)
            operations = capacity.count_at_pads(landed, self.pad, n) + capacity.count_at_pads(
                took_off, self.departure_pad, n
            )
            self.step_use["fato"] = operations.float()
            self.step_use["emergency"] = capacity.count_at_pads(landed & emergency, self.pad, n).float()
            v = self.vertiport_counters
            v["stand_occupancy"] = v["stand_occupancy"] + capacity.count_at_pads(self.standing(), self.pad, n)
            v["charger_occupancy"] = v["charger_occupancy"] + self.step_use["charging"]
            v["fato_operations"] = v["fato_operations"] + self.step_use["fato"]
        return landed

    def _alight(self, landed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Passengers whose destination an aircraft just landed on leave it; returns (delivered per
        aircraft, whether the landing was its first on that pad this episode)."""
        pad = self.pad.clamp_min(0)
        alight = landed[..., None] & (self.seats == pad[..., None])
        delivered = alight.sum(-1).float()
        if self.ledger is not None:
            self.ledger.alight(alight, self.t + 1)
        self.seats = self.seats - (self.seats - EMPTY_SEAT) * alight
        landed_here = (pad[..., None] == self._vertiport_ids) & landed[..., None]
        first_visit = (landed_here & ~self.visited).any(-1)
        self.visited = self.visited | landed_here
        return delivered, first_visit

    def _finish(self, outcome: dict[str, torch.Tensor]) -> dict:
        """Boarding, geometry, safety, counters and reward, and the observation: the rest of a step,
        after the arrivals. One phase, so a compiled step writes each intermediate once (11 % faster
        than four compiled phases at 4 096 environments)."""
        self._board()
        geometry = self._geometry()
        collision, separation_loss = self._check_safety(geometry)
        self._count(outcome, collision, separation_loss)
        reward = self._reward(outcome, geometry, collision)
        return {**self._observation(geometry), "reward": reward}

    def _board(self) -> None:
        self.seats, _ = self.queues.board(self.pad, self.seats, self.standing(), self.t)

    def _check_safety(self, geometry: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(collision, separation lost) per aircraft (B, J): between airborne aircraft only (parked
        aircraft share a pad)."""
        flying = (self.pad < 0) & ~self.lost
        pair = flying[:, :, None] & flying[:, None, :] & self._not_self
        nearest_flying_m = (geometry["aircraft_m"] + self._far_m * ~pair).amin(-1)
        return nearest_flying_m < self.config.collision_distance_m, nearest_flying_m < self.config.separation_distance_m

    def _count(self, outcome: dict[str, torch.Tensor], collision: torch.Tensor, separation_loss: torch.Tensor) -> None:
        """The per-agent and per-episode counters the info entries report."""
        delivered = outcome["delivered"]
        c = self.counters
        c["services"] = c["services"] + delivered
        c["landings"] = c["landings"] + outcome["landed"]
        c["separation_losses"] = c["separation_losses"] + separation_loss
        c["collisions"] = c["collisions"] + collision
        c["lost"] = self.lost.float()
        if self.config.reserve.enabled:
            below = (self.pad < 0) & ~self.lost & (self.energy_kwh < self.reserve_kwh - 1e-4)
            c["reserve_breaches"] = c["reserve_breaches"] + below
        e = self.episode
        e["passengers_arrived"] = e["passengers_arrived"] + outcome["arrived"]
        e["passengers_lost"] = e["passengers_lost"] + outcome["turned_away"] + outcome["gave_up"] + outcome["stranded"]
        e["passengers_served"] = e["passengers_served"] + delivered.sum(-1)

    def _reward(
        self, outcome: dict[str, torch.Tensor], geometry: dict[str, torch.Tensor], collision: torch.Tensor
    ) -> torch.Tensor:
        """(B, J, 1), SPEC §5: R_indiv^j, zeroed by a near collision, plus the common R_comm."""
        w = self.config.reward
        delivered, landed = outcome["delivered"], outcome["landed"]
        state_terms = self._state_terms(geometry)
        if w.shaping == "potential":
            state_terms, self._potential = w.shaping_gamma * state_terms - self._potential, state_terms
        first_visit = outcome["first_visit"]
        if w.vertiport_visit_limit is not None:  # self.visited already holds this step's landing
            first_visit = first_visit & (self.visited.sum(-1) <= w.vertiport_visit_limit)
        individual = w.service * delivered + w.vertiport_visit * first_visit + w.landing * landed + state_terms
        individual = individual * (~collision & ~self.lost) - w.lost_penalty * outcome["runs_out"]
        common = w.common * delivered.sum(-1, keepdim=True) / self.num_agents
        return (individual + common)[..., None]

    def _action_indices(self, tensordict: TensorDictBase) -> torch.Tensor:
        """("agents", "action") as (num_envs, J) long indices: integer indices, or one-hots of any dtype."""
        key = (GROUP, "action")
        action = tensordict.get(key, None)
        if action is None:
            raise KeyError(
                f"step() needs {key} in the tensordict: (num_envs, J) = ({self.num_envs}, "
                f"{self.num_agents}) integer action indices in [0, {NUM_ACTIONS}), or one-hots"
            )
        b, j = self.num_envs, self.num_agents
        if action.shape == (b, j, NUM_ACTIONS):  # one-hots (TorchRL's OneHot spec), bool, integer or float
            if action.is_floating_point() and bool(action.isnan().any()):
                raise ValueError(f"{key} holds NaN; a one-hot action must hold exactly one 1 per agent")
            if not bool(((action == 1).sum(-1) == 1).all() & ((action == 0) | (action == 1)).all()):
                raise ValueError(
                    f"{key} has shape {tuple(action.shape)} but is not a one-hot: every agent's "
                    f"{NUM_ACTIONS} entries must hold exactly one 1 and zeros"
                )
            return action.to(self.device).float().argmax(-1)
        if action.shape != (b, j):
            raise ValueError(
                f"{key} has shape {tuple(action.shape)}; expected ({b}, {j}) action indices in "
                f"[0, {NUM_ACTIONS}) or ({b}, {j}, {NUM_ACTIONS}) one-hots"
            )
        if action.dtype == torch.bool or action.is_floating_point() or action.is_complex():
            raise TypeError(
                f"{key} has dtype {action.dtype}; action indices must be integers (torch.long) in "
                f"[0, {NUM_ACTIONS}), or give ({b}, {j}, {NUM_ACTIONS}) one-hots"
            )
        action = action.to(device=self.device, dtype=torch.long)
        if bool(((action < 0) | (action >= NUM_ACTIONS)).any()):
            bad = action[(action < 0) | (action >= NUM_ACTIONS)][0].item()
            raise ValueError(f"{key} holds {bad}; allowed action indices are 0..{NUM_ACTIONS - 1}")
        return action

    def _given_mask(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """("agents", "action_mask") of the step's input as (num_envs, J, actions) bools, or None."""
        key = (GROUP, "action_mask")
        mask = tensordict.get(key, None)
        if mask is None:
            return None
        expected = (self.num_envs, self.num_agents, NUM_ACTIONS)
        if tuple(mask.shape) != expected or mask.dtype != torch.bool:
            raise ValueError(
                f"{key} has shape {tuple(mask.shape)} and dtype {mask.dtype}; expected {expected} "
                "torch.bool (True: allowed), as the env's last output holds, or leave it out"
            )
        return mask.to(self.device)

    def _state_terms(self, geometry: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, J) the reward terms that depend on the state: energy share − seated distance / (Γ/2)."""
        w = self.config.reward
        seated_m = geometry["seat_m"].clamp_min(0.0).sum(-1)
        return w.energy * self.energy_kwh / self.config.battery.capacity_kwh - w.seat_distance * seated_m / (
            self.half_width_m / 2
        )

    # ------------------------------------------------------------------ observation
    def _geometry(self) -> dict[str, torch.Tensor]:
        """Every distance a step needs, computed once per step from the current positions."""
        x, y, z = self.position_m.unbind(-1)
        pads_x, pads_y = self.vertiport_xy[..., 0], self.vertiport_xy[..., 1]  # (N,), or (B, N) per environment
        if self.cities is not None:
            pads_x, pads_y = pads_x[:, None], pads_y[:, None]
        horizontal_m = torch.hypot(x[..., None] - pads_x, y[..., None] - pads_y)
        vertiport_m = torch.hypot(horizontal_m, z[..., None])  # 3-D distance to each pad, (B, J, N)
        occupied = self.seats >= 0
        seat_m = (vertiport_m.gather(-1, self.seats.clamp_min(0)) + 1.0) * occupied - 1.0
        return {
            # Exact differences, not cdist's |a|²+|b|²−2a·b matrix product (taken from J > 25): that
            # is off by tens of metres at the map's coordinates, and by a different amount on each
            # CPU's BLAS, which decided collisions and nearest-aircraft ties differently across CPUs.
            "aircraft_m": torch.cdist(self.position_m, self.position_m, compute_mode=EXACT_CDIST),  # (B, J, J)
            "vertiport_horizontal_m": horizontal_m,
            "vertiport_m": vertiport_m,
            "seat_m": seat_m,  # (B, J, Λ) to each seated passenger's destination, −1 for an empty seat
        }

    def _action_mask(self, nearest_m: torch.Tensor, nearest_pad: torch.Tensor) -> torch.Tensor:
        """(B, J, actions) which actions the state allows; ``nearest_m``, ``nearest_pad``: each
        aircraft's nearest pad and its horizontal distance."""
        flying = (self.pad < 0) & ~self.lost
        # A move is allowed if it stays in [-Γ, Γ]²; each axis has only five distinct offsets.
        always = torch.ones_like(flying)
        axis_ok: dict[tuple[int, float], torch.Tensor] = {}

        def stays_inside(axis: int, unit: float) -> torch.Tensor:
            if (axis, unit) not in axis_ok:
                coordinate = self.position_m[..., axis] + unit * self.step_m
                axis_ok[axis, unit] = (
                    always
                    if unit == 0
                    else coordinate <= self.half_width_m
                    if unit > 0
                    else coordinate >= -self.half_width_m
                )
            return axis_ok[axis, unit]

        moves = [stays_inside(0, dx) & stays_inside(1, dy) & flying for dx, dy in MOVE_DIRECTIONS]
        can_land = (nearest_m <= self.config.landing_radius_m) & flying
        if not self.config.land_at_departure:
            can_land = can_land & (nearest_pad != self.departure_pad)
        on_pad = self.standing()
        can_take_off = on_pad & (self.energy_kwh >= self.per_pad(self.takeoff_min_kwh, self.pad.clamp_min(0)) - 1e-4)
        if self.capacity_on:  # a landing needs a free stand and a FATO there; a take-off a FATO
            parked = capacity.count_at_pads(on_pad, self.pad, self.num_vertiports).gather(1, nearest_pad)
            room = (parked < self.stands[nearest_pad]) & (self.fatos[nearest_pad] > 0)
            fato = self.fatos[self.pad.clamp_min(0)] > 0
            # What the capacity alone forbids: a LAND or TAKE_OFF asked for there counts as refused.
            self.capacity_blocked = {"land": can_land & ~room, "take_off": can_take_off & ~fato}
            can_land, can_take_off = can_land & room, can_take_off & fato
        # Without hover, HOLD stays valid on a pad and for a lost aircraft. In the air a move toward
        # the centre always stays inside [-Γ, Γ]² when a move is at most Γ long, so no mask row is
        # empty; only longer moves need HOLD kept where nothing else is allowed.
        hold = always
        if not self.config.airborne_hold:
            hold = ~flying
            if self.step_m > self.half_width_m:
                hold = hold | ~(torch.stack(moves, -1).any(-1) | can_land)
        mask = torch.stack([hold, *moves, can_take_off, can_land], -1)
        if self.config.reserve.enabled:
            mask = self._divert(mask, nearest_m, nearest_pad)
        return mask

    def _divert(self, mask, nearest_m, nearest_pad) -> torch.Tensor:
        """A diverted aircraft may only LAND (within the radius, at its departure pad too: an
        emergency) or take the allowed move that brings it closest to its nearest pad; counts the
        diversions. Idempotent: the mask of the same state again (a partial reset recomputes every
        sub-environment's) diverts no one new, so it counts nothing twice."""
        diverted = self._diversion(nearest_m)
        after = self.position_m[..., None, :2] + self.move_table[_EAST : _SOUTH_EAST + 1]  # (B, J, 8, 2)
        to_pad_m = (after - self._pad_xy(nearest_pad)[..., None, :]).norm(dim=-1)
        within = nearest_m <= self.config.landing_radius_m
        forced = reserve.forced_moves(mask, to_pad_m, within, _EAST, _LAND, self._far_m)
        self.counters["diversions"] = self.counters["diversions"] + (diverted & ~self.diverted)
        self.diverted = diverted
        return torch.where(diverted[..., None], forced, mask)

    def _observation(self, geometry: dict[str, torch.Tensor]) -> dict:
        """Observation, action mask, state and counters of the current state, as plain tensors."""
        shared = observation.shared_features(self)
        nearest_m, nearest_pad = geometry["vertiport_horizontal_m"].min(-1)
        return {
            "observation": observation.agent_observation(self, geometry, shared),
            "action_mask": self._action_mask(nearest_m, nearest_pad),
            "nearest_pad": nearest_pad,
            "state": observation.global_state(self, geometry, shared),
            "done": (self.t >= self.num_steps)[:, None],
            **observation.info(self),
        }

"""Every parameter of the simulator, with its default and a validation that names the bad value.

Sources of the defaults are listed in docs/environment.md.
"""

from __future__ import annotations

import dataclasses
import math
import re
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Iterator, List, Optional

from uam_torchrl.env.demand import DEMAND_PROFILES
from uam_torchrl.env.energy import AircraftParams, BatteryParams

OBS_MODES = ("pomdp", "fomdp")
INITIAL_PAD_MODES = ("random", "round_robin")
SHAPING_MODES = ("paper", "potential")
DEPLETION_MODES = ("lost", "none")
OBSERVATION_FRAMES = ("map", "egocentric")
# The root every refusal of an env setting names its key under: the schema's name, as a Python user
# who built ``EnvConfig(...)`` typed it; :func:`keys_as_typed` renames it where the user typed another.
SCHEMA_ROOT = "EnvConfig"
_SCHEMA_KEY = re.compile(rf"\b{SCHEMA_ROOT}(?=[.:\s]|$)")


@contextmanager
def keys_as_typed(root: str) -> Iterator[None]:
    """Refusals of env settings raised inside name their keys under ``root``, as the user typed them:
    ``env`` on the command line (``env.reserve.soc = 1.5 is not allowed``), a constructor's own
    argument name in Python. The same exception type, message otherwise unchanged."""
    try:
        yield
    except ValueError as error:
        message = str(error.args[0]) if error.args else ""
        if not _SCHEMA_KEY.search(message):
            raise
        renamed = type(error)(_SCHEMA_KEY.sub(root, message), *error.args[1:])
        for note in getattr(error, "__notes__", []):
            renamed.add_note(note)
        raise renamed.with_traceback(error.__traceback__) from error.__cause__


def check_number(where: str, value, *, low: float | None = None, strict: bool = True, high: float | None = None):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    allowed = "a finite number"
    if ok and low is not None:
        ok = value > low if strict else value >= low
        allowed += f" {'>' if strict else '>='} {low:g}"
    if ok and high is not None:
        ok = value <= high
        allowed += f" <= {high:g}"
    if not ok:
        raise ValueError(f"{where} = {value!r} is not allowed; expected {allowed}")


def check_int(where: str, value, *, low: int):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{where} = {value!r} is not allowed; expected an integer >= {low}")


def check_choice(where: str, value, allowed: tuple[str, ...]):
    if value not in allowed:
        raise ValueError(f"{where} = {value!r} is not allowed; expected one of {allowed}")


def hourly_profile(profile, where: str = "EnvConfig.demand.profile") -> Optional[tuple[float, ...]]:
    """The 24 hourly rate multipliers of ``profile`` (None: constant rates), or a clear refusal."""
    if profile is None:
        return None
    if isinstance(profile, str):
        check_choice(where, profile, tuple(DEMAND_PROFILES))
        return DEMAND_PROFILES[profile]
    values = list(profile) if isinstance(profile, (list, tuple)) or hasattr(profile, "__len__") else None
    if values is None or len(values) != 24:
        raise ValueError(
            f"{where} = {profile!r} is not allowed; expected null, one of {tuple(DEMAND_PROFILES)}, or a list of "
            "24 hourly multipliers"
        )
    for k, value in enumerate(values):
        check_number(f"{where}[{k}]", value, low=0.0, strict=False)
    return tuple(float(v) for v in values)


@dataclass
class DemandConfig:
    """Passenger demand (SPEC §4: the paper gives no demand model)."""

    # Poisson arrival rate per vertiport, in map order; None takes each site's `arrivals_per_h` from the map.
    arrivals_per_h: Optional[List[float]] = None
    demand_scale: float = 1.0  # multiplies every rate, for demand sweeps
    gravity_exponent: float = 1.1  # P(j | i) ∝ m_j / d_ij^exponent
    initial_queue_s: float = 600.0  # 10 minutes of arrivals waiting at t = 0
    queue_capacity: int = 32  # per vertiport; arrivals to a full queue are turned away (counted lost)
    patience_s: float = 1800.0  # a passenger waiting longer leaves (counted lost)
    # Demand by time of day (beyond the paper): None, the paper's constant rates; a named profile of
    # DEMAND_PROFILES; or 24 hourly multipliers (hour 0 first). The clock starts each episode at
    # start_hour, or uniformly in [start_hour, start_hour_max] when that is set.
    profile: Optional[Any] = None
    start_hour: float = 8.0
    start_hour_max: Optional[float] = None

    def validate(self, where: str = "EnvConfig.demand") -> None:
        if self.arrivals_per_h is not None:
            if not isinstance(self.arrivals_per_h, (list, tuple)):
                raise ValueError(
                    f"{where}.arrivals_per_h = {self.arrivals_per_h!r} is not allowed; "
                    "expected a list of rates (one per vertiport) or None"
                )
            for k, rate in enumerate(self.arrivals_per_h):
                check_number(f"{where}.arrivals_per_h[{k}]", rate, low=0.0, strict=False)
        check_number(f"{where}.demand_scale", self.demand_scale, low=0.0, strict=False)
        check_number(f"{where}.gravity_exponent", self.gravity_exponent, low=0.0, strict=False)
        check_number(f"{where}.initial_queue_s", self.initial_queue_s, low=0.0, strict=False)
        check_int(f"{where}.queue_capacity", self.queue_capacity, low=1)
        check_number(f"{where}.patience_s", self.patience_s, low=0.0)
        hourly_profile(self.profile, where=f"{where}.profile")
        check_number(f"{where}.start_hour", self.start_hour, low=0.0, strict=False, high=24.0)
        if self.start_hour_max is not None:
            check_number(f"{where}.start_hour_max", self.start_hour_max, low=self.start_hour, strict=False, high=24.0)


@dataclass
class RewardWeights:
    """Weights of the reward terms of SPEC §5 (paper Sec. IV-A-4); 1.0 everywhere is the paper's reward."""

    service: float = 1.0  # per passenger delivered this step (Σ_ξ 1_j(ϱ_ξ))
    vertiport_visit: float = 1.0  # per vertiport landed on for the first time this episode (Σ_n 1_j(ν_n))
    # How many first visits an episode pays per aircraft: None pays every pad (the paper's Σ_n, which on
    # its 5 pads is at most 5); k pays the first k, so a 28-pad map cannot pay 28 for touring.
    vertiport_visit_limit: Optional[int] = None
    landing: float = 0.0  # per landing of any kind (not in the paper; for ablations)
    seat_distance: float = 1.0  # × −Σ_λ d'(u_j, target_λ) / (Γ/2) over occupied seats
    energy: float = 1.0  # × e_j / e_max
    common: float = 1.0  # × R_comm = Σ_j services_j / J, paid to every agent
    # "paper": the seat-distance and energy terms are paid every step, as the paper writes them.
    # "potential": they form a potential Φ = energy − seat distance and each step pays Φ(s') − Φ(s)
    # (potential-based shaping): flying passengers home and charging still pay, idling no longer does.
    # The default is "potential" (docs/environment.md §7): the paper's reported rewards are small and
    # positive for every algorithm, which the literal per-step reading (−500 for standing still) cannot
    # give, and that reading ranks a dispatcher serving 74 passengers below random flight.
    shaping: str = "potential"
    # γ of the potential shaping: a step pays γ·Φ(s') − Φ(s). 1.0 (the default) is the undiscounted
    # difference of the first runs; set to the learner's algo.gamma it is Ng et al.'s form, whose
    # discounted episode sum telescopes to γ^T·Φ(s_T) − Φ(s_0). Without the γ the discounted return
    # keeps (1 − γ)·Σ Φ(s_t), a per-step pay for holding a full battery (docs/environment.md §7).
    shaping_gamma: float = 1.0
    lost_penalty: float = 10.0  # subtracted once, on the step an aircraft runs out of energy airborne

    def validate(self, where: str = "EnvConfig.reward") -> None:
        check_choice(f"{where}.shaping", self.shaping, SHAPING_MODES)
        if self.vertiport_visit_limit is not None:
            check_int(f"{where}.vertiport_visit_limit", self.vertiport_visit_limit, low=1)
        check_number(f"{where}.shaping_gamma", self.shaping_gamma, low=0.0, strict=False, high=1.0)
        if self.shaping == "paper" and self.shaping_gamma != 1.0:
            raise ValueError(
                f"{where}.shaping_gamma = {self.shaping_gamma!r} is not allowed with {where}.shaping = "
                "'paper' (it pays the state terms every step, there is no potential to discount); "
                "expected 1.0, or shaping = 'potential'"
            )
        for name in ("service", "vertiport_visit", "landing", "seat_distance", "energy", "common", "lost_penalty"):
            check_number(f"{where}.{name}", getattr(self, name))


@dataclass
class CapacityConfig:
    """Vertiport capacity (beyond the paper; docs/environment.md §4): FATOs (take-offs + landings per
    step), parking stands (aircraft on the ground) and chargers (aircraft charging at once) at every
    pad. None: each vertiport's value in the map YAML (``fatos``, ``stands``, ``chargers``; absent:
    unconstrained, as the paper's map); an integer: that value at every pad."""

    fatos: Optional[int] = None
    stands: Optional[int] = None
    chargers: Optional[int] = None

    def validate(self, where: str = "EnvConfig.capacity") -> None:
        for name in ("fatos", "stands", "chargers"):
            if getattr(self, name) is not None:
                check_int(f"{where}.{name}", getattr(self, name), low=0)


@dataclass
class ReserveConfig:
    """Energy that must remain when an aircraft lands (beyond the paper; docs/environment.md §3):
    ``minutes`` of cruise power, or a state of charge ``soc``; both None (default): no reserve, the
    paper's rules. With either set, a take-off needs the reserve on top of the energy to reach the
    nearest other pad, and an airborne aircraft near the reserve is diverted to its nearest pad."""

    minutes: Optional[float] = None
    soc: Optional[float] = None

    @property
    def enabled(self) -> bool:
        return self.minutes is not None or self.soc is not None

    def kwh(self, capacity_kwh: float, cruise_power_w: float) -> float:
        if self.minutes is not None:
            return self.minutes * 60.0 * cruise_power_w / 3.6e6
        return (self.soc or 0.0) * capacity_kwh

    def validate(self, where: str = "EnvConfig.reserve") -> None:
        if self.minutes is not None and self.soc is not None:
            raise ValueError(
                f"{where}.minutes = {self.minutes!r} and {where}.soc = {self.soc!r} are not allowed together; "
                "expected one of them (or neither: no reserve)"
            )
        if self.minutes is not None:
            check_number(f"{where}.minutes", self.minutes, low=0.0, strict=False)
        if self.soc is not None:
            check_number(f"{where}.soc", self.soc, low=0.0, strict=False)
            if self.soc >= 1.0:
                raise ValueError(f"{where}.soc = {self.soc!r} is not allowed; expected a share in [0, 1)")


@dataclass
class ObservationConfig:
    """How many other aircraft and pads one agent's observation holds (docs/environment.md Section 6).

    Unset (None), the paper's layout: a distance to every other aircraft (agent order) and to every
    pad (map order), O(J + N) per agent and O(J²) per environment. Set to k, the k nearest (within
    D_th in POMDP), sorted by distance and padded with −1: a fixed size whatever J and N are.
    ``vertiport_queues`` (beyond the paper, default off): also the queue of each pad it sees, in
    the order of its pad distances. ``frame="egocentric"`` (beyond the paper, for transfer between
    maps): pads, seats' destinations and other aircraft as positions relative to the aircraft, no
    index of the map in any entry; it needs both k set, so that its size depends on neither J nor N.
    """

    nearest_aircraft: Optional[int] = None
    nearest_vertiports: Optional[int] = None
    vertiport_queues: bool = False
    frame: str = "map"

    def validate(self, where: str = "EnvConfig.observation") -> None:
        for name in ("nearest_aircraft", "nearest_vertiports"):
            if getattr(self, name) is not None:
                check_int(f"{where}.{name}", getattr(self, name), low=1)
        check_choice(f"{where}.frame", self.frame, OBSERVATION_FRAMES)
        if self.frame == "egocentric" and (self.nearest_aircraft is None or self.nearest_vertiports is None):
            raise ValueError(
                f"{where}.frame = 'egocentric' is not allowed with nearest_aircraft = {self.nearest_aircraft!r} "
                f"and nearest_vertiports = {self.nearest_vertiports!r}: its size must not depend on the fleet or "
                "the map, so set both to an integer >= 1 (e.g. nearest_aircraft=4 nearest_vertiports=5)"
            )
        if not isinstance(self.vertiport_queues, bool):
            raise ValueError(
                f"{where}.vertiport_queues = {self.vertiport_queues!r} is not allowed; expected true or false"
            )


CITY_SPLITS = ("train", "eval")


@dataclass
class CitiesConfig:
    """Each environment of a batch its own generated city (beyond the paper; ``env=cities``, issue
    #47): maps from the generator (``uam_torchrl.env.maps.generate_city``) of seeds in a range, with
    a number of pads and a mean arrival rate each seed draws from the ranges below, all in one area
    of half-width Γ = ``half_width_m``. Off (``enabled`` false, the default): every environment
    flies ``map_file``. ``split="train"``: each reset draws a training city at random from the
    env's own stream; ``"eval"``: the held-out cities in turn (environment b's r-th episode flies
    city (b + r·B) mod M), what an evaluation sets. The two seed ranges may not overlap."""

    enabled: bool = False
    train_seeds: List[int] = field(default_factory=lambda: [0, 500])  # [first, stop)
    eval_seeds: List[int] = field(default_factory=lambda: [1_000_000, 1_000_020])  # [first, stop), held out
    vertiports: List[int] = field(default_factory=lambda: [4, 10])  # [fewest, most] pads
    mean_arrivals_per_h: List[float] = field(default_factory=lambda: [10.0, 30.0])  # [low, high] per pad
    half_width_m: float = 32_000.0  # Γ of every city: the Dallas area
    split: str = "train"

    def validate(self, where: str = "EnvConfig.cities") -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"{where}.enabled = {self.enabled!r} is not allowed; expected true or false")
        for name in ("train_seeds", "eval_seeds", "vertiports", "mean_arrivals_per_h"):
            value = list(getattr(self, name)) if isinstance(getattr(self, name), (list, tuple)) else None
            if value is None or len(value) != 2 or any(isinstance(v, bool) for v in value):
                raise ValueError(f"{where}.{name} = {getattr(self, name)!r} is not allowed; expected [low, high]")
        for name in ("train_seeds", "eval_seeds"):
            first, stop = getattr(self, name)
            if not (isinstance(first, int) and isinstance(stop, int) and 0 <= first < stop):
                raise ValueError(
                    f"{where}.{name} = {[first, stop]!r} is not allowed; expected [first, stop) integers, "
                    "0 <= first < stop"
                )
        (train_first, train_stop), (eval_first, eval_stop) = self.train_seeds, self.eval_seeds
        if train_first < eval_stop and eval_first < train_stop:
            raise ValueError(
                f"{where}.eval_seeds = {list(self.eval_seeds)!r} is not allowed: it overlaps train_seeds = "
                f"{list(self.train_seeds)!r}, and held-out cities must never be drawn in training"
            )
        fewest, most = self.vertiports
        if not (isinstance(fewest, int) and isinstance(most, int) and 2 <= fewest <= most):
            raise ValueError(
                f"{where}.vertiports = {[fewest, most]!r} is not allowed; expected integers 2 <= fewest <= most"
            )
        low, high = self.mean_arrivals_per_h
        check_number(f"{where}.mean_arrivals_per_h[0]", low, low=0.0, strict=False)
        check_number(f"{where}.mean_arrivals_per_h[1]", high, low=low, strict=False)
        check_number(f"{where}.half_width_m", self.half_width_m, low=3_000.0)
        check_choice(f"{where}.split", self.split, CITY_SPLITS)

    def seeds(self) -> range:
        first, stop = self.train_seeds if self.split == "train" else self.eval_seeds
        return range(first, stop)


# The simulator's first rules (SPEC's readings before the Monte Carlo calibration), kept one switch
# away: `env=spec_v1` in Hydra (conf/env/spec_v1.yaml holds the same values), EnvConfig(**SPEC_V1_RULES).
SPEC_V1_RULES = {
    "landing_radius_m": 1_600.0,
    "depletion": "lost",
    "airborne_hold": True,
    "land_at_departure": True,
    "reward": {"shaping": "paper"},
}


@dataclass
class EnvConfig:
    map_file: str = "dallas"  # a packaged map name or a path to a map YAML
    num_agents: int = 10  # J
    aircraft: AircraftParams = field(default_factory=AircraftParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    demand: DemandConfig = field(default_factory=DemandConfig)
    reward: RewardWeights = field(default_factory=RewardWeights)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    dt_s: float = 30.0  # one climb to cruise altitude takes 30 s (Joby)
    episode_length_s: float = 3600.0  # T = 60 min
    obs_mode: str = "pomdp"
    observation_range_m: float = 15_000.0  # D_th
    collision_distance_m: float = 150.0  # C_th: a near mid-air collision
    separation_distance_m: float = 555.0  # 0.3 NM: loss of separation, reported as a metric
    # A descent snaps to a pad within this horizontal distance (about 1.8 cruise steps): the radius
    # that best reproduces the paper's Monte Carlo row (docs/environment.md §12; SPEC's first reading
    # was 1 600 m).
    landing_radius_m: float = 4_000.0
    initial_pads: str = "random"  # uniformly random pads, as the paper (Sec. V-A); or "round_robin": j mod N
    # Rules the paper leaves open (docs/environment.md §4, calibrated on its Monte Carlo row in §12).
    # depletion: what 0 kWh in the air does. "lost": the aircraft is lost for the episode (SPEC's
    # first reading); "none": e_j = max(e_j − cost, 0) as the paper writes it, the aircraft flies on.
    depletion: str = "none"
    airborne_hold: bool = False  # HOLD (hover in place) in the air; the paper's action set has no hover
    # LAND on the pad just taken off from; False: "horizontal moving from one vertiport to another".
    land_at_departure: bool = False
    reserve: ReserveConfig = field(default_factory=ReserveConfig)
    capacity: CapacityConfig = field(default_factory=CapacityConfig)
    cities: CitiesConfig = field(default_factory=CitiesConfig)
    # torch.compile of the step's tensor phases: true, false, or null (auto: on a CPU from 1 024
    # environments, where the compile pays back at once). The same bits either way; not a rule.
    compile: Optional[bool] = None

    def __post_init__(self) -> None:
        # Hydra/OmegaConf may hand nested sections over as dicts.
        for name, cls in (
            ("aircraft", AircraftParams),
            ("battery", BatteryParams),
            ("demand", DemandConfig),
            ("reward", RewardWeights),
            ("observation", ObservationConfig),
            ("reserve", ReserveConfig),
            ("capacity", CapacityConfig),
            ("cities", CitiesConfig),
        ):
            value = getattr(self, name)
            if isinstance(value, dict):
                setattr(self, name, cls(**value))
        self.validate()

    @property
    def num_steps(self) -> int:
        return round(self.episode_length_s / self.dt_s)

    def validate(self) -> None:
        if not isinstance(self.map_file, str) or not self.map_file:
            raise ValueError(f"EnvConfig.map_file = {self.map_file!r} is not allowed; expected a map name or path")
        check_int("EnvConfig.num_agents", self.num_agents, low=1)
        self.aircraft.validate("EnvConfig.aircraft")
        self.battery.validate("EnvConfig.battery")
        self.demand.validate("EnvConfig.demand")
        self.reward.validate("EnvConfig.reward")
        self.observation.validate("EnvConfig.observation")
        self.reserve.validate("EnvConfig.reserve")
        self.capacity.validate("EnvConfig.capacity")
        self.cities.validate("EnvConfig.cities")
        if self.cities.enabled:
            self._check_cities()
        check_number("EnvConfig.dt_s", self.dt_s, low=0.0)
        check_number("EnvConfig.episode_length_s", self.episode_length_s, low=0.0)
        steps = self.episode_length_s / self.dt_s
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(
                f"EnvConfig.episode_length_s = {self.episode_length_s!r} is not allowed; expected a whole "
                f"number (>= 1) of steps of dt_s = {self.dt_s!r}"
            )
        check_choice("EnvConfig.obs_mode", self.obs_mode, OBS_MODES)
        check_choice("EnvConfig.initial_pads", self.initial_pads, INITIAL_PAD_MODES)
        check_choice("EnvConfig.depletion", self.depletion, DEPLETION_MODES)
        for name in ("airborne_hold", "land_at_departure"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"EnvConfig.{name} = {getattr(self, name)!r} is not allowed; expected true or false")
        if self.compile is not None and not isinstance(self.compile, bool):
            raise ValueError(
                f"EnvConfig.compile = {self.compile!r} is not allowed; expected true, false or null (auto)"
            )
        check_number("EnvConfig.observation_range_m", self.observation_range_m, low=0.0)
        check_number("EnvConfig.collision_distance_m", self.collision_distance_m, low=0.0, strict=False)
        check_number("EnvConfig.separation_distance_m", self.separation_distance_m, low=0.0, strict=False)
        check_number("EnvConfig.landing_radius_m", self.landing_radius_m, low=0.0)

    def evaluated(self) -> "EnvConfig":
        """The config an evaluation flies: with per-environment maps, the held-out cities
        (``cities.split = "eval"``); otherwise this one. Training and its validation keep theirs."""
        if not self.cities.enabled or self.cities.split == "eval":
            return self
        return dataclasses.replace(self, cities=dataclasses.replace(self.cities, split="eval"))

    def _check_cities(self) -> None:
        """What per-environment maps do not carry (yet), refused by name."""
        if self.observation.frame != "egocentric":
            raise ValueError(
                f"EnvConfig.cities.enabled = true is not allowed with observation.frame = {self.observation.frame!r}: "
                "the map layout names pads by index, which means another pad on every city; expected "
                "observation.frame=egocentric (env=cities sets it)"
            )
        if self.demand.arrivals_per_h is not None:
            raise ValueError(
                f"EnvConfig.cities.enabled = true is not allowed with demand.arrivals_per_h = "
                f"{list(self.demand.arrivals_per_h)!r}: each city has its own pads and rates; expected null "
                "(cities.mean_arrivals_per_h sets their range, demand.demand_scale scales them)"
            )
        limits = {name: getattr(self.capacity, name) for name in ("fatos", "stands", "chargers")}
        if any(value is not None for value in limits.values()):
            raise ValueError(
                f"EnvConfig.cities.enabled = true is not allowed with capacity = {limits!r}: per-environment maps do "
                "not carry vertiport capacity; expected capacity.fatos, .stands and .chargers null"
            )


def env_config_from_mapping(mapping) -> EnvConfig:
    """An EnvConfig from a dict or OmegaConf node (a Hydra `env` group), checked key by key.

    Unknown or mistyped keys raise a ValueError that names the key; values are validated as usual.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    schema = OmegaConf.structured(EnvConfig)
    try:
        merged = OmegaConf.merge(schema, mapping)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        reason = str(err).splitlines()[0]
        raise ValueError(f"{SCHEMA_ROOT}.{err.full_key} is not allowed: {reason}") from None

"""Invariants that hold for any valid action sequence, seed and demand (hypothesis)."""

import torch
from hypothesis import given
from hypothesis import strategies as st

from uam_torchrl.env import NUM_ACTIONS, EnvConfig, UAMEnv
from uam_torchrl.env.config import DemandConfig

from uam_torchrl.algorithms import build_algorithm
from uam_torchrl.config import AlgoConfig

MONOTONE_AGENT = ("services", "landings", "vertiport_types", "energy_used_kwh", "separation_losses",
                  "collisions", "lost")
MONOTONE_EPISODE = ("passengers_arrived", "passengers_lost", "passengers_served")


def biased_valid_action(mask, preference, generator):
    """Random valid action, with per-action preference weights so that rare events (landing) happen."""
    scores = torch.rand(mask.shape, generator=generator) * preference * mask
    return scores.argmax(-1)


def check_pomdp_distances(env, td):
    """Observed distances are −1 exactly where the true distance exceeds D_th."""
    position = td["agents", "info", "position_m"]
    layout, d_th, scale = env.obs_layout, env.config.observation_range_m, env.half_width_m
    obs = td["agents", "observation"]
    true_aircraft = torch.cdist(position, position)
    others = torch.tensor([[k for k in range(env.num_agents) if k != a] for a in range(env.num_agents)])
    true_aircraft = true_aircraft.gather(2, others.expand(env.num_envs, -1, -1))
    pads = torch.nn.functional.pad(env.vertiport_xy, (0, 1))
    true_vertiport = torch.linalg.vector_norm(position[..., None, :] - pads, dim=-1)
    for name, true in (("aircraft_distance", true_aircraft), ("vertiport_distance", true_vertiport)):
        seen = obs[..., layout[name]]
        beyond = true > d_th + 0.5  # half a metre of float32 slack at the boundary
        within = true < d_th - 0.5
        assert (seen[beyond] == -1.0).all(), name
        assert (seen[within] >= 0).all(), name
        assert torch.allclose(seen[within], true[within] / scale, atol=1e-4), name


@given(
    seed=st.integers(0, 2**31 - 1),
    policy_seed=st.integers(0, 2**31 - 1),
    demand_scale=st.sampled_from([0.0, 1.0, 8.0]),
    preference=st.lists(st.floats(0.05, 1.0), min_size=NUM_ACTIONS, max_size=NUM_ACTIONS),
    obs_mode=st.sampled_from(["pomdp", "fomdp"]),
    purposeful=st.sampled_from([0.0, 0.5, 0.9]),
)
def test_invariants_over_random_valid_rollouts(seed, policy_seed, demand_scale, preference, obs_mode, purposeful):
    """``purposeful`` is the share of agents following the greedy dispatcher each step; the rest act at random."""
    config = EnvConfig(obs_mode=obs_mode, demand=DemandConfig(demand_scale=demand_scale, queue_capacity=16),
                       episode_length_s=1800.0)
    env = UAMEnv(config, num_envs=3, seed=seed)
    generator = torch.Generator().manual_seed(policy_seed)
    weights = torch.tensor(preference)
    dispatcher = build_algorithm(AlgoConfig(name="greedy", actor="greedy", critic="none"), env).policy
    td = env.reset()
    capacity = config.battery.capacity_kwh
    half = env.half_width_m
    previous = None
    served = 0.0
    for _ in range(70):  # crosses one automatic reset (60 steps per episode)
        mask = td["agents", "action_mask"]
        assert mask.any(-1).all(), "an agent has no valid action"
        energy = td["agents", "info", "energy_kwh"]
        assert (energy >= 0).all() and (energy <= capacity + 1e-4).all()
        position = td["agents", "info", "position_m"]
        assert (position[..., :2].abs() <= half + 1e-3).all()
        assert ((position[..., 2] == 0) | (position[..., 2] == config.aircraft.cruise_altitude_m)).all()
        seats_used = td["agents", "observation"][..., env.obs_layout["seat_destination"]].sum(-1)
        assert (seats_used <= config.aircraft.seats).all()
        i = td["info"]
        assert torch.equal(i["passengers_arrived"], i["passengers_waiting"] + i["passengers_aboard"]
                           + i["passengers_served"] + i["passengers_lost"])
        assert (i["passengers_waiting"] <= config.demand.queue_capacity * env.num_vertiports).all()
        if obs_mode == "pomdp":
            check_pomdp_distances(env, td)
        if previous is not None:
            fresh = td["agents", "observation"][..., env.obs_layout["time_left"]][:, 0, 0] == 1.0
            same = ~fresh
            for name in MONOTONE_AGENT:
                assert (td["agents", "info", name][same] >= previous["agents", "info", name][same]).all(), name
            for name in MONOTONE_EPISODE:
                assert (td["info", name][same] >= previous["info", name][same]).all(), name
        previous = td
        served = served + td["info", "passengers_served"].sum()
        td = td.clone()
        action = biased_valid_action(mask, weights, generator)
        chosen = torch.rand(action.shape, generator=generator) < purposeful
        td["agents", "action"] = torch.where(chosen, dispatcher(td.clone())["agents", "action"], action)
        _, td = env.step_and_maybe_reset(td)
    if purposeful > 0 and demand_scale > 0:
        assert served > 0, "the rollout delivered nobody: alighting went untested"

"""The perfect-information model of one episode: a time-expanded network solved with HiGHS.

Nodes are (pad, state). The fleet moves on two kinds of arcs: waiting on a pad for a step (and
charging), and a flight i→j leaving at state t and standing on j at t + leg_steps[i][j]. Passengers
are flows of one commodity per destination: a group boards at its origin within its window, rides
flights and waits aboard on pads (at most ``seats`` per aircraft on every arc), and counts once it
reaches its destination. Energy flows with the fleet (:func:`_add_energy`): the aircraft on an arc
hold at most a full battery each and a take-off at least its minimum each; a flight spends at least
its deficit per aircraft, a pad charges at most full power per waiting aircraft (and per charger).

Solved as an LP it is the bound; with integer aircraft arcs it is the plan (and its dual bound is a
tighter bound still, since every real schedule has integer aircraft counts). instance.relaxations
lists what the model relaxes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import highspy
import numpy as np

from uam_torchrl.oracle.instance import Instance

INF = highspy.kHighsInf
ENERGY_MODELS = ("arcs", "fleet")


class _Builder:
    """Columns and rows of a sparse LP, gathered in numpy arrays (no Python object per nonzero)."""

    def __init__(self):
        self.lower, self.upper, self.integer = [], [], []  # per block of columns
        self.size = 0
        self.rows_lower, self.rows_upper = [], []
        self.entries_row, self.entries_col, self.entries_value = [], [], []
        self.num_rows = 0
        self.objective = np.zeros(self.size)  # per column, set once all columns are in

    def add_columns(self, count: int, *, lower=0.0, upper=INF, integer=False) -> np.ndarray:
        index = np.arange(self.size, self.size + count)
        self.size += count
        self.lower.append(np.broadcast_to(np.asarray(lower, dtype=float), (count,)))
        self.upper.append(np.broadcast_to(np.asarray(upper, dtype=float), (count,)))
        self.integer.append(np.full(count, integer))
        return index

    def add_rows(self, lower, upper, count: int) -> np.ndarray:
        index = np.arange(self.num_rows, self.num_rows + count)
        self.num_rows += count
        self.rows_lower.append(np.broadcast_to(np.asarray(lower, dtype=float), (count,)))
        self.rows_upper.append(np.broadcast_to(np.asarray(upper, dtype=float), (count,)))
        return index

    def add_entries(self, rows, cols, values) -> None:
        rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
        self.entries_row.append(rows)
        self.entries_col.append(cols)
        self.entries_value.append(np.broadcast_to(np.asarray(values, dtype=float), rows.shape))

    def model(self, maximize: bool, integer: bool) -> highspy.HighsLp:
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = self.size, self.num_rows
        lp.col_cost_ = np.asarray(self.objective, dtype=float)
        lp.col_lower_ = np.concatenate(self.lower)
        lp.col_upper_ = np.concatenate(self.upper)
        lp.row_lower_ = np.concatenate(self.rows_lower)
        lp.row_upper_ = np.concatenate(self.rows_upper)
        rows = np.concatenate(self.entries_row)
        cols = np.concatenate(self.entries_col)
        values = np.concatenate(self.entries_value)
        order = np.lexsort((rows, cols))  # column-major
        rows, cols, values = rows[order], cols[order], values[order]
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = np.searchsorted(cols, np.arange(self.size + 1)).astype(np.int32)
        lp.a_matrix_.index_ = rows.astype(np.int32)
        lp.a_matrix_.value_ = values
        lp.sense_ = highspy.ObjSense.kMaximize if maximize else highspy.ObjSense.kMinimize
        if integer:
            kinds = np.concatenate(self.integer)
            lp.integrality_ = [highspy.HighsVarType.kInteger if k else highspy.HighsVarType.kContinuous for k in kinds]
        return lp


@dataclass
class Network:
    """The model's variables of one instance: which column is which arc."""

    instance: Instance
    builder: _Builder
    flights: np.ndarray  # (F, 3) origin, destination, departure state
    flight_cols: np.ndarray  # (F,)
    wait_cols: np.ndarray  # (N, T) waiting on pad p from state t to t + 1
    delivered_cols: np.ndarray  # the passenger columns whose flow counts as delivered
    seat_rows: tuple[np.ndarray, np.ndarray]  # per flight arc (F,), per waiting arc (N, T): seats' rows


def build_network(instance: Instance, *, stops: bool = True, energy: str = "arcs") -> Network:
    """The model of ``instance``. ``stops=False`` carries every passenger on one direct flight (no
    stop, no waiting aboard): a restriction, for plans only, never for the bound. ``energy``: "arcs"
    (the energy each arc's aircraft hold, :func:`_add_energy`) or "fleet" (the fleet's total deficit,
    :func:`_add_fleet_energy`): weaker, but its branch and bound finds plans 3-10 times faster."""
    if energy not in ENERGY_MODELS:
        raise ValueError(f"energy = {energy!r} is not allowed; expected one of {ENERGY_MODELS}")
    b = _Builder()
    flights, flight_cols, wait_cols = _add_fleet(b, instance)
    (_add_energy if energy == "arcs" else _add_fleet_energy)(b, instance, flights, flight_cols, wait_cols)
    delivered, seat_rows = _add_passengers(b, instance, flights, flight_cols, wait_cols, stops)
    b.objective = np.zeros(b.size)
    b.objective[delivered] = 1.0
    return Network(instance, b, flights, flight_cols, wait_cols, delivered, seat_rows)


def _add_fleet(b: _Builder, inst: Instance) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The aircraft arcs and their conservation: (flights (F, 3), flight columns, wait columns (N, T))."""
    n, horizon, legs = inst.num_pads, inst.num_steps, inst.leg_steps
    wait_cols = b.add_columns(n * horizon, integer=True).reshape(n, horizon)
    flights = np.array(
        [(i, j, t) for i in range(n) for j in range(n) if i != j for t in range(horizon - legs[i, j] + 1)],
        dtype=np.int64,
    ).reshape(-1, 3)
    flight_cols = b.add_columns(len(flights), integer=True)
    # At every (p, t < T) what leaves equals what arrives, or what starts there at t = 0.
    supply = np.zeros((n, horizon))
    supply[:, 0] = inst.start_count
    node_row = b.add_rows(supply.ravel(), supply.ravel(), n * horizon).reshape(n, horizon)
    b.add_entries(node_row.ravel(), wait_cols.ravel(), 1.0)
    b.add_entries(node_row[flights[:, 0], flights[:, 2]], flight_cols, 1.0)
    arrive_t = flights[:, 2] + legs[flights[:, 0], flights[:, 1]]
    inner = arrive_t < horizon
    b.add_entries(node_row[flights[inner, 1], arrive_t[inner]], flight_cols[inner], -1.0)
    for p in range(n):
        b.add_entries(node_row[p, 1:], wait_cols[p, :-1], -1.0)
    return flights, flight_cols, wait_cols


def _add_charging(b: _Builder, inst: Instance, wait_cols) -> np.ndarray:
    """Charge columns (N, T), one per waiting arc: at most full power per waiting aircraft, and at
    most full power per charger at the pad (where the pad's chargers are limited)."""
    n, horizon = inst.num_pads, inst.num_steps
    per_pad = INF if inst.chargers is None else np.repeat(inst.chargers * inst.charge_kwh_per_step, horizon)
    charge = b.add_columns(n * horizon, upper=per_pad).reshape(n, horizon)
    rows = b.add_rows(-INF, 0.0, n * horizon)
    b.add_entries(rows, charge.ravel(), 1.0)
    b.add_entries(rows, wait_cols.ravel(), -inst.charge_kwh_per_step)
    return charge


def _add_energy(b: _Builder, inst: Instance, flights, flight_cols, wait_cols) -> None:
    """Energy flows with the fleet: E on every arc is the energy its aircraft hold as they leave
    (at most a full battery each; a take-off at least the minimum each); a flight delivers E less its
    deficit per aircraft, a waiting arc E plus what it charged (at most full power per aircraft, and
    per charger); a node passes on at most what reaches it (at t = 0: the start batteries)."""
    n, horizon = inst.num_pads, inst.num_steps
    i, k, t = flights.T
    energy_flight = b.add_columns(len(flights))
    energy_wait = b.add_columns(n * horizon).reshape(n, horizon)
    charge = _add_charging(b, inst, wait_cols)
    # Per flight: minimum·f ≤ E ≤ capacity·f.
    rows = b.add_rows(-INF, 0.0, len(flights))
    b.add_entries(rows, energy_flight, 1.0)
    b.add_entries(rows, flight_cols, -inst.capacity_kwh)
    rows = b.add_rows(0.0, INF, len(flights))
    b.add_entries(rows, energy_flight, 1.0)
    b.add_entries(rows, flight_cols, -inst.takeoff_kwh[i, k])
    # Per waiting arc: E + charge ≤ capacity·w.
    rows = b.add_rows(-INF, 0.0, n * horizon)
    b.add_entries(rows, energy_wait.ravel(), 1.0)
    b.add_entries(rows, charge.ravel(), 1.0)
    b.add_entries(rows, wait_cols.ravel(), -inst.capacity_kwh)
    # Per node (p, t < T): what leaves ≤ what arrives (or the start batteries at t = 0).
    supply = np.zeros((n, horizon))
    supply[:, 0] = inst.start_count * inst.initial_kwh
    node = b.add_rows(-INF, supply.ravel(), n * horizon).reshape(n, horizon)
    b.add_entries(node[i, t], energy_flight, 1.0)
    b.add_entries(node.ravel(), energy_wait.ravel(), 1.0)
    arrive_t = t + inst.leg_steps[i, k]
    inner = arrive_t < horizon
    b.add_entries(node[k[inner], arrive_t[inner]], energy_flight[inner], -1.0)
    b.add_entries(node[k[inner], arrive_t[inner]], flight_cols[inner], inst.flight_deficit_kwh[i[inner], k[inner]])
    for p in range(n):
        b.add_entries(node[p, 1:], energy_wait[p, :-1], -1.0)
        b.add_entries(node[p, 1:], charge[p, :-1], -1.0)


def _add_fleet_energy(b: _Builder, inst: Instance, flights, flight_cols, wait_cols) -> None:
    """The fleet's battery deficit D(t), kWh below full summed over aircraft, before the take-offs
    at t: D(0) = J·(capacity − initial); D(t + 1) ≥ D(t) + Σ deficit·f(t) − Σ charge(t), charging at
    most full power per waiting aircraft (and per charger); D(t) + Σ take-off·f(t) ≤ J·capacity, D ≥ 0.
    A relaxation of :func:`_add_energy`'s (it sums that model's nodes of each step)."""
    n, horizon, j = inst.num_pads, inst.num_steps, inst.num_aircraft
    full = j * inst.capacity_kwh
    lower, upper = np.zeros(horizon + 1), np.full(horizon + 1, full)
    lower[0] = upper[0] = j * (inst.capacity_kwh - inst.initial_kwh)
    deficit = b.add_columns(horizon + 1, lower=lower, upper=upper)
    charge = _add_charging(b, inst, wait_cols)
    i, k, t = flights.T
    balance = b.add_rows(0.0, INF, horizon)
    b.add_entries(balance, deficit[1:], 1.0)
    b.add_entries(balance, deficit[:-1], -1.0)
    b.add_entries(balance[t], flight_cols, -inst.flight_deficit_kwh[i, k])
    for p in range(n):
        b.add_entries(balance, charge[p], 1.0)
    takeoff = b.add_rows(-INF, full, horizon)
    b.add_entries(takeoff, deficit[:-1], 1.0)
    b.add_entries(takeoff[t], flight_cols, inst.takeoff_kwh[i, k])


def _add_passengers(b: _Builder, inst: Instance, flights, flight_cols, wait_cols, stops: bool):
    n, horizon, seats = inst.num_pads, inst.num_steps, inst.seats
    groups = inst.passengers
    to_go = inst.passenger_steps  # (N, N) fewest steps from a pad to a destination
    legs = inst.leg_steps
    i_f, j_f, t_f = flights.T
    arrive_f = t_f + legs[i_f, j_f]
    seat_rows_flight = b.add_rows(-INF, 0.0, len(flights))
    b.add_entries(seat_rows_flight, flight_cols, -float(seats))
    seat_rows_wait = b.add_rows(-INF, 0.0, n * horizon).reshape(n, horizon)
    b.add_entries(seat_rows_wait.ravel(), wait_cols.ravel(), -float(seats))
    delivered_cols = []
    for d in range(n):
        mine = groups.destination == d
        if not mine.any():
            continue
        first = int(groups.first_step[mine].min())
        # Nodes (p, t) where a passenger for d can be and still reach d by the end.
        reachable = np.zeros((n, horizon + 1), dtype=bool)
        for p in range(n):
            if p != d:
                reachable[p, first : max(first, horizon - to_go[p, d] + 1)] = True
        node = np.full((n, horizon + 1), -1, dtype=np.int64)
        node[reachable] = b.add_rows(0.0, 0.0, int(reachable.sum()))
        # Flights that carry d's passengers: from a reachable node, to d or to a reachable node.
        carry = (i_f != d) & reachable[i_f, t_f] & ((j_f == d) | reachable[j_f, np.minimum(arrive_f, horizon)])
        if not stops:
            carry &= j_f == d
        cols = b.add_columns(int(carry.sum()))
        b.add_entries(seat_rows_flight[carry], cols, 1.0)
        b.add_entries(node[i_f[carry], t_f[carry]], cols, -1.0)
        into_node = j_f[carry] != d
        b.add_entries(node[j_f[carry][into_node], arrive_f[carry][into_node]], cols[into_node], 1.0)
        delivered_cols.append(cols[~into_node])
        # Waiting aboard on a pad: (p, t) → (p, t + 1), both reachable.
        wait_ok = reachable[:, :horizon] & reachable[:, 1:] & stops
        p_w, t_w = np.nonzero(wait_ok)
        wcols = b.add_columns(len(p_w))
        b.add_entries(seat_rows_wait[p_w, t_w], wcols, 1.0)
        b.add_entries(node[p_w, t_w], wcols, -1.0)
        b.add_entries(node[p_w, t_w + 1], wcols, 1.0)
        # Boarding: group g at its origin, any state of its window from which d can still be reached.
        for g in np.nonzero(mine)[0]:
            o, start, last = int(groups.origin[g]), int(groups.first_step[g]), int(groups.last_step[g])
            states = np.arange(start, min(last, horizon - 1) + 1)
            states = states[reachable[o, states]]
            if states.size == 0:
                continue
            ycols = b.add_columns(states.size)
            b.add_entries(node[o, states], ycols, 1.0)
            limit = b.add_rows(-INF, float(groups.count[g]), 1)
            b.add_entries(np.repeat(limit, states.size), ycols, 1.0)
    delivered = np.concatenate(delivered_cols) if delivered_cols else np.zeros(0, dtype=np.int64)
    return delivered, (seat_rows_flight, seat_rows_wait)


def reachability_bound(instance: Instance) -> float:
    """The passengers some aircraft could still fetch and deliver in time, were seats, fleet and
    batteries unlimited: a group counts if an aircraft can stand on its origin (from the nearest start
    pad, legs and stops as fast as the network allows) within its window, early enough to reach its
    destination by the end. A relaxation of the LP (its every constraint but timing dropped), looser,
    and free to compute: the bound where the LP is too large (100 aircraft on dfw_metro: 1.7 M columns)."""
    groups, steps = instance.passengers, instance.passenger_steps
    starts = np.nonzero(instance.start_count)[0]
    first_stand = steps[starts].min(0)  # (N,) the earliest state an aircraft can stand on each pad
    earliest = np.maximum(groups.first_step, first_stand[groups.origin])
    latest = np.minimum(groups.last_step, instance.num_steps - steps[groups.origin, groups.destination])
    return float(groups.count[earliest <= latest].sum())


@dataclass(frozen=True)
class Solution:
    """A solve of the model: its status, the deliveries of its solution, the most any solution can
    deliver (the LP optimum; or the MIP's bound), and the aircraft on every arc."""

    status: str
    objective: float
    dual_bound: float
    seconds: float
    flight_counts: np.ndarray | None  # (F,) aircraft on each flight arc
    wait_counts: np.ndarray | None  # (N, T)
    carried_on_flights: np.ndarray | None = None  # (F,) passengers the solution puts on each flight arc
    carried_on_waits: np.ndarray | None = None  # (N, T)


def _run(lp: highspy.HighsLp, *, threads: int, time_limit_s: float | None, start=None, **options):
    """(status, info, column values, row values) of HiGHS on ``lp``, quiet; values None without a
    solution. ``start``: (columns, values) of a partial solution for a MIP to complete and improve."""
    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    highs.setOptionValue("threads", threads)
    if time_limit_s is not None:
        highs.setOptionValue("time_limit", float(time_limit_s))
    for name, value in options.items():
        highs.setOptionValue(name, value)
    highs.passModel(lp)
    if start is not None:
        columns, values = start
        highs.setSolution(len(columns), np.asarray(columns, dtype=np.int32), np.asarray(values, dtype=float))
    highs.run()
    status, info = highs.modelStatusToString(highs.getModelStatus()), highs.getInfo()
    if info.primal_solution_status != 2:  # no feasible solution
        return status, info, None, None
    solution = highs.getSolution()
    return status, info, np.asarray(solution.col_value), np.asarray(solution.row_value)


def _solution(network: Network, status, info, values, rows, seconds, *, integer: bool) -> Solution:
    if values is None:
        return Solution(status, float("nan"), float("nan"), seconds, None, None)
    flights, waits = values[network.flight_cols], values[network.wait_cols]
    seats = network.instance.seats
    carried_f = rows[network.seat_rows[0]] + seats * flights
    carried_w = rows[network.seat_rows[1]] + seats * waits
    if integer:
        flights, waits = np.rint(flights).astype(np.int64), np.rint(waits).astype(np.int64)
    objective = float(info.objective_function_value)
    bound = float(info.mip_dual_bound) if integer and np.isfinite(info.mip_dual_bound) else objective
    return Solution(status, objective, bound, seconds, flights, waits, carried_f, carried_w)


def solve_bound(network: Network, *, threads: int = 1, time_limit_s: float | None = None) -> Solution:
    """The LP relaxation: the bound. Interior point with crossover (the simplex alone takes 10-20 times
    as long on these networks, which are highly degenerate)."""
    started = time.perf_counter()
    outcome = _run(
        network.builder.model(maximize=True, integer=False),
        threads=threads,
        time_limit_s=time_limit_s,
        solver="ipm",
    )
    return _solution(network, *outcome, time.perf_counter() - started, integer=False)


def rounded_fleet(network: Network, relaxed: Solution) -> tuple[np.ndarray, np.ndarray]:
    """Integer aircraft on every arc near the LP's (columns, counts): the fleet's network alone is
    totally unimodular, so the flow that carries the most of the LP's passengers is integral at a
    simplex vertex. A start for branch and bound (36 deliveries where the LP has 118: a poor plan, but
    one at once)."""
    rounding = _Builder()
    flights, flight_cols, wait_cols = _add_fleet(rounding, network.instance)
    weight = np.zeros(rounding.size)
    weight[flight_cols] = relaxed.carried_on_flights
    weight[wait_cols.ravel()] = relaxed.carried_on_waits.ravel()
    rounding.objective = weight
    _, _, values, _ = _run(rounding.model(maximize=True, integer=False), threads=1, time_limit_s=None, solver="simplex")
    columns = np.concatenate([network.wait_cols.ravel(), network.flight_cols])
    counts = np.rint(np.concatenate([values[wait_cols.ravel()], values[flight_cols]]))
    return columns, counts


def solve_plan(
    network: Network, *, start: Solution | None = None, time_limit_s: float = 30.0, threads: int = 1
) -> Solution:
    """An integer solution of ``network`` (integer aircraft on every arc; passengers may stay
    fractional), the best HiGHS's branch and bound finds within ``time_limit_s``, from the rounded
    fleet flows of ``start`` (an LP solution of a network with the same fleet) when given. Its
    heuristics get ten times their default effort, and it stops within one passenger of its bound: on
    an episode of the paper's setting that found 105 of an LP optimum of 118 in 30 s and 116 in 120 s
    (with stops; 117 in 30 s on the direct-flight network), where the default effort found 31 in 30 s.
    """
    started = time.perf_counter()
    highs_options = dict(
        mip_heuristic_effort=0.5,
        mip_lp_solver="ipm",
        mip_abs_gap=1.0,  # deliveries are whole passengers: one short of the bound is as good as it gets
    )
    initial = None if start is None or start.flight_counts is None else rounded_fleet(network, start)
    outcome = _run(
        network.builder.model(maximize=True, integer=True),
        threads=threads,
        time_limit_s=time_limit_s,
        start=initial,
        **highs_options,
    )
    return _solution(network, *outcome, time.perf_counter() - started, integer=True)

"""Every passenger of an episode by name: who arrived where and when, and what became of them.

``UAMEnv(..., record_passengers=True)`` keeps a :class:`PassengerLedger` (``env.ledger``). It gives
every passenger the env draws an id: the order of drawing within the episode (step, then vertiport,
then arrival order; the initial queue's arrivals, stamped at steps ≤ 0, first), which is the order
``PassengerQueues.arrive`` draws them in, those turned away at a full queue included. An id ring
beside the queue's ring of destinations (``PassengerQueues.ids``) and an id per seat
(``PassengerLedger.seat_ids``, (B, J, Λ)) follow each passenger from the queue into a seat and out,
and the ledger writes each fate as it happens, with batched scatters: no Python loop runs over
passengers, aircraft or seats while the env steps (``episodes`` loops over the batch to read out).

Steps are the env's states: a passenger who arrives at step a is in the queue from state a on;
boarding happens at a state (after that step's arrivals and expiry), so ``boarding_step`` is the
state it boarded at (0: at reset); a delivery or a stranding happens during the step from state s
to s + 1 and is written s + 1. The queue removes a passenger of arrival step a at state a + P
(P = ``patience_steps``), before that state's boarding; the initial queue is all there at state 0
(a reset expires no one), so the last state at which a passenger may board is
``deadline_step = max(a + P − 1, 0)``, and one who gave up has ``lost_step = deadline_step + 1``.
A passenger turned away is lost at its arrival (``lost_step = max(a, 0)``).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

# A passenger's fate, as ``outcome`` names it; the last two: still aboard / still waiting when the
# episode ended (or when the ledger was read, for an episode still running).
OUTCOMES = ("delivered", "gave_up", "turned_away", "stranded", "aboard_at_end", "waiting_at_end")
DELIVERED, GAVE_UP, TURNED_AWAY, STRANDED, ABOARD, WAITING = range(len(OUTCOMES))
# The columns of one passenger (``episodes`` and eval_passengers.csv.gz, after its "episode"); −1
# in boarding_step, aircraft, delivery_step and lost_step: it never happened.
COLUMNS = (
    "passenger",
    "origin",
    "destination",
    "arrival_step",
    "deadline_step",
    "boarding_step",
    "aircraft",
    "delivery_step",
    "lost_step",
    "outcome",
)
# What the ledger stores per passenger, one int32 column each (the id and the deadline are derived).
_STORED = tuple(name for name in COLUMNS if name not in ("passenger", "deadline_step"))
ORIGIN, DESTINATION, ARRIVAL, BOARDING, AIRCRAFT, DELIVERY, LOST, OUTCOME = range(len(_STORED))
NO_ID = -1


class PassengerLedger:
    """The passengers of ``num_envs`` episodes at a time, one row each; and of each sub-environment's
    last finished episode, kept until the next one finishes (a reset after the last step, as
    ``step_and_maybe_reset`` and a later rollout's reset do, must not lose it).

    ``queues``: the env's PassengerQueues (the ledger attaches its id ring to them); ``clock()``: the
    env's current step per sub-environment, (B,). Rows live in a (B, capacity, columns) int32 table
    that doubles when an episode draws more. Each write is one scatter of the few entries a mask
    selects (``nonzero``: on a GPU, one synchronisation per write; a recorded step runs eager anyway).
    """

    def __init__(
        self,
        queues,
        num_agents: int,
        num_seats: int,
        num_steps: int,
        clock: Callable[[], torch.Tensor],
        capacity: int = 64,
    ):
        b, dev = queues.num_envs, queues.device
        self.num_envs, self.num_agents, self.num_steps = b, num_agents, num_steps
        self.patience_steps = queues.patience_steps
        self.device, self.clock = dev, clock
        self.num_vertiports = queues.num_vertiports
        queues.ids = torch.full(queues.destination.shape, NO_ID, dtype=torch.int32, device=dev)
        queues.ledger = self
        seats = (b, num_agents, num_seats)
        self.seat_ids = torch.full(seats, NO_ID, dtype=torch.int32, device=dev)
        self.capacity = capacity
        self.current = self._bank(capacity)
        self.finished = self._bank(capacity)
        self.has_finished = torch.zeros(b, dtype=torch.bool, device=dev)
        self._offsets()

        def columns(*names):
            return torch.tensor(names, dtype=torch.long, device=dev)[None, :]

        self._draw_columns = columns(ORIGIN, DESTINATION, ARRIVAL, LOST, OUTCOME)
        self._board_columns = columns(BOARDING, AIRCRAFT, OUTCOME)
        self._deliver_columns = columns(DELIVERY, OUTCOME)
        self._lost_columns = columns(LOST, OUTCOME)

    def _bank(self, capacity: int) -> dict[str, torch.Tensor]:
        b, dev = self.num_envs, self.device
        return {
            "table": torch.full((b, capacity, len(_STORED)), -1, dtype=torch.int32, device=dev),
            "drawn": torch.zeros(b, dtype=torch.long, device=dev),
            "start_pads": torch.zeros(b, self.num_agents, dtype=torch.long, device=dev),
            "start_hour": torch.zeros(b, dtype=torch.float32, device=dev),
        }

    def _offsets(self) -> None:
        self._row_offset = torch.arange(self.num_envs, device=self.device) * self.capacity

    def _grow(self, needed: int) -> None:
        capacity = max(2 * self.capacity, needed)
        for bank in (self.current, self.finished):
            grown = torch.full((self.num_envs, capacity, len(_STORED)), -1, dtype=torch.int32, device=self.device)
            grown[:, : self.capacity] = bank["table"]
            bank["table"] = grown
        self.capacity = capacity
        self._offsets()

    def _put(
        self, ids: torch.Tensor, keep: torch.Tensor, columns: torch.Tensor, now: torch.Tensor, code: int, seat=False
    ) -> None:
        """Write step ``now[b]`` (B,), then (``seat``: ids (B, J, Λ)) the aircraft j, then ``code``,
        into ``columns`` of the rows ``ids`` (B, ...) of sub-environment b where ``keep``."""
        where = keep.nonzero(as_tuple=True)
        env = where[0]
        rows = (self._row_offset[env] + ids[where])[:, None]
        values = [now[env].to(torch.int32), torch.full_like(env, code, dtype=torch.int32)]
        if seat:
            values.insert(1, where[1].to(torch.int32))
        self.current["table"].view(-1, len(_STORED)).index_put_((rows, columns), torch.stack(values, -1))

    # ------------------------------------------------------------------ episodes
    def archive(self, ended: torch.Tensor) -> None:
        """Keep the episodes of the sub-environments in ``ended`` (B,) as their last finished ones."""
        for name, value in self.current.items():
            self.finished[name] = torch.where(ended.view(-1, *[1] * (value.dim() - 1)), value, self.finished[name])
        self.has_finished = self.has_finished | ended

    def begin(self, mask: torch.Tensor, start_pads: torch.Tensor, start_hour: torch.Tensor) -> None:
        """A new episode in the sub-environments of ``mask`` (B,), from ``start_pads`` (B, J) at ``start_hour``."""
        c = self.current
        c["table"] = c["table"].masked_fill(mask[:, None, None], -1)  # nothing boarded, delivered or lost
        c["drawn"] = c["drawn"].masked_fill(mask, 0)
        c["start_pads"] = torch.where(mask[:, None], start_pads, c["start_pads"])
        c["start_hour"] = torch.where(mask, start_hour, c["start_hour"])
        self.seat_ids = self.seat_ids.masked_fill(mask[:, None, None], NO_ID)

    # ------------------------------------------------------------------ hooks (PassengerQueues, UAMEnv)
    def draw(
        self, step: torch.Tensor, new: torch.Tensor, cell: torch.Tensor, destination: torch.Tensor, kept: torch.Tensor
    ) -> torch.Tensor:
        """The ``new`` (B, N) passengers of ``step`` (B,), listed as ``cell`` (their flat queue index),
        ``destination``; ``kept``: not turned away. Returns their ids, int32."""
        per_env = new.sum(-1)
        drawn = self.current["drawn"]
        needed = int((drawn + per_env).max())
        if needed > self.capacity:
            self._grow(needed)
        env = cell // self.num_vertiports
        first = per_env.cumsum(0) - per_env
        ids = drawn[env] + torch.arange(cell.numel(), device=self.device) - first[env]
        arrival = step.to(torch.int32)[env]
        rows = (self._row_offset[env] + ids)[:, None]
        values = [
            (cell % self.num_vertiports).to(torch.int32),
            destination.to(torch.int32),
            arrival,
            torch.where(kept, -1, arrival.clamp_min(0)),
            torch.where(kept, WAITING, TURNED_AWAY).to(torch.int32),
        ]
        self.current["table"].view(-1, len(_STORED)).index_put_((rows, self._draw_columns), torch.stack(values, -1))
        self.current["drawn"] = drawn + per_env
        return ids.to(torch.int32)

    def board(self, ids: torch.Tensor, boards: torch.Tensor, now: torch.Tensor) -> None:
        """The passengers ``ids`` (B, J, Λ) of the queue fronts board the seats where ``boards``, at ``now`` (B,)."""
        self.seat_ids = torch.where(boards, ids, self.seat_ids)
        self._put(ids, boards, self._board_columns, now, ABOARD, seat=True)

    def give_up(self, ids: torch.Tensor, leaving: torch.Tensor) -> None:
        """The passengers ``ids`` (B, N, Q) of the queues' rings where ``leaving`` gave up, now (the env's
        clock: expiry runs after the step has advanced it)."""
        self._put(ids, leaving, self._lost_columns, self.clock(), GAVE_UP)

    def alight(self, alight: torch.Tensor, now: torch.Tensor) -> None:
        """The seated passengers where ``alight`` (B, J, Λ) reached their destination, at ``now`` (B,)."""
        self._put(self.seat_ids, alight, self._deliver_columns, now, DELIVERED)
        self.seat_ids = self.seat_ids.masked_fill(alight, NO_ID)

    def strand(self, runs_out: torch.Tensor, now: torch.Tensor) -> None:
        """The passengers aboard the aircraft that ran out of energy, ``runs_out`` (B, J), at ``now`` (B,)."""
        aboard = runs_out[..., None] & (self.seat_ids >= 0)
        self._put(self.seat_ids, aboard, self._lost_columns, now, STRANDED)
        self.seat_ids = self.seat_ids.masked_fill(aboard, NO_ID)

    # ------------------------------------------------------------------ read-out
    def episodes(self) -> list[dict]:
        """Per sub-environment, its episode as plain values: the current one once it has reached the
        last step, else the last finished one, else the current one so far ("finished" says which).

        Each is a dict of ``COLUMNS`` (numpy arrays over its passengers in id order; outcome as the
        names of ``OUTCOMES``), "start_pads" (J ints), "start_hour", "finished", "steps" (the steps
        it has run)."""
        t = self.clock().cpu()
        done = t >= self.num_steps
        use_finished = (~done & self.has_finished.cpu()).tolist()
        banks = [{k: v.cpu().numpy() for k, v in bank.items()} for bank in (self.current, self.finished)]
        names = np.array(OUTCOMES)
        out = []
        for b in range(self.num_envs):
            bank = banks[1] if use_finished[b] else banks[0]
            n = int(bank["drawn"][b])
            table = bank["table"][b, :n].astype(np.int64)
            row = {name: np.ascontiguousarray(table[:, k]) for k, name in enumerate(_STORED)}
            arrival = row["arrival_step"]
            out.append(
                {
                    "passenger": np.arange(n, dtype=np.int64),
                    "origin": row["origin"],
                    "destination": row["destination"],
                    "arrival_step": arrival,
                    "deadline_step": np.maximum(arrival + self.patience_steps - 1, 0),
                    "boarding_step": row["boarding_step"],
                    "aircraft": row["aircraft"],
                    "delivery_step": row["delivery_step"],
                    "lost_step": row["lost_step"],
                    "outcome": names[row["outcome"]],
                    "start_pads": tuple(int(p) for p in bank["start_pads"][b]),
                    "start_hour": float(bank["start_hour"][b]),
                    "finished": bool(use_finished[b] or done[b]),
                    "steps": self.num_steps if use_finished[b] else int(t[b]),
                }
            )
        return out

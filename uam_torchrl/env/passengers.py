"""Passenger demand and vertiport queues, vectorized over environments (SPEC §4).

Each vertiport of each environment keeps a FIFO ring buffer of the destinations of its waiting
passengers. Arrivals are Poisson, destinations follow a gravity model, impatient passengers leave,
and aircraft standing on a pad board passengers first-come first-served.

Patience needs no per-passenger clock: the queue always holds the most recent arrivals (boarding
and leaving both take from the front), so the passengers who have waited ``patience_steps`` are
exactly those beyond the arrivals of the last ``patience_steps`` steps, kept as a rolling sum. Each
slot still records its passenger's arrival step, for the waiting times of those who board
(``wait_histogram``): a measurement, which no rule reads. With a passenger ledger (env/ledger.py)
each slot also holds its passenger's id (``ids``), and arrivals, expiry and boarding report to it.
"""

from __future__ import annotations

import math

import torch

from uam_torchrl.env.streams import Streams

EMPTY_SEAT = -1


def gravity_probabilities(xy_m: list[tuple[float, float]], masses: list[float], exponent: float) -> torch.Tensor:
    """(N, N) destination probabilities P(j | i) ∝ m_j / d_ij^exponent over j ≠ i.

    A row whose other sites all have zero mass falls back to uniform over the other sites, so every
    passenger still has a destination.
    """
    n = len(xy_m)
    probs = torch.zeros(n, n, dtype=torch.float64)
    for i in range(n):
        for j in range(n):
            if i != j:
                d = math.hypot(xy_m[i][0] - xy_m[j][0], xy_m[i][1] - xy_m[j][1])
                probs[i, j] = masses[j] / max(d, 1.0) ** exponent
        if probs[i].sum() <= 0:
            probs[i] = 1.0
            probs[i, i] = 0.0
    return probs / probs.sum(-1, keepdim=True)


class PassengerQueues:
    """Waiting passengers of ``num_envs`` environments × N vertiports, at most ``capacity`` each."""

    def __init__(
        self,
        num_envs: int,
        arrivals_per_step: torch.Tensor,  # (N,) Poisson mean per step
        destination_probs: torch.Tensor,  # (N, N)
        capacity: int,
        patience_steps: int,
        device: torch.device,
    ):
        self.num_envs = num_envs
        self.num_vertiports = arrivals_per_step.numel()
        self.capacity = capacity
        self.patience_steps = patience_steps
        self.device = device
        self.rate = arrivals_per_step.to(device=device, dtype=torch.float32).expand(num_envs, -1).contiguous()
        self.destination_cdf = destination_probs.cumsum(-1).to(device=device, dtype=torch.float32)
        shape = (num_envs, self.num_vertiports, capacity)
        # int8 destinations and a step-major ring keep these buffers small and their reads contiguous.
        self.destination = torch.full(shape, EMPTY_SEAT, dtype=torch.int8, device=device)
        self.arrival_step = torch.zeros(shape, dtype=torch.int32, device=device)
        # Passengers boarded this episode after waiting k steps, k = 0 .. patience_steps.
        self.wait_histogram = torch.zeros(num_envs, patience_steps + 1, device=device)
        # Accepted arrivals per step, ring-indexed by step mod patience, and their rolling sum.
        self.recent_arrivals = torch.zeros(
            patience_steps, num_envs, self.num_vertiports, dtype=torch.long, device=device
        )
        self.recent_total = torch.zeros(num_envs, self.num_vertiports, dtype=torch.long, device=device)
        self.head = torch.zeros(num_envs, self.num_vertiports, dtype=torch.long, device=device)
        self.count = torch.zeros(num_envs, self.num_vertiports, dtype=torch.long, device=device)
        self._slots = torch.arange(capacity, device=device)
        self._cells = torch.arange(num_envs * self.num_vertiports, device=device)
        # With a passenger ledger (env/ledger.py, UAMEnv(record_passengers=True)), which sets both:
        # each slot's passenger id, a ring beside ``destination``, and the ledger the queues report to.
        self.ids: torch.Tensor | None = None
        self.ledger = None

    def clear(self, env_mask: torch.Tensor) -> None:
        self.head.masked_fill_(env_mask[:, None], 0)
        self.count.masked_fill_(env_mask[:, None], 0)
        self.recent_arrivals.masked_fill_(env_mask[:, None], 0)
        self.recent_total.masked_fill_(env_mask[:, None], 0)
        self.wait_histogram.masked_fill_(env_mask[:, None], 0.0)

    def arrive(
        self,
        step: torch.Tensor,
        streams: Streams | torch.Generator,
        env_mask: torch.Tensor | None = None,
        rate_scale: torch.Tensor | None = None,
    ):
        """Poisson arrivals at ``step`` (B,) with gravity-model destinations, drawn from ``streams``
        (one generator, or one per block of sub-environments); ``rate_scale`` (B,) multiplies each
        environment's rates (the time of day's demand), the same draws either way.

        Returns (arrived, turned_away) per env, (B,). Steps must come in increasing order, one call
        per step (``expire`` relies on it); envs outside ``env_mask`` are left untouched.
        """
        streams = Streams.of(streams)
        rate = self.rate if rate_scale is None else self.rate * rate_scale[:, None]
        new = streams.poisson(rate).long()
        if env_mask is not None:
            new = new * env_mask[:, None]
        cell = torch.repeat_interleave(self._cells, new.flatten())  # one entry per arriving passenger
        u = streams.rand_per_env(new.sum(-1), total=cell.numel())
        cdf = self.destination_cdf  # (N, N), or (B, N, N) with a map per environment
        rows = cdf[cell % self.num_vertiports] if cdf.dim() == 2 else cdf.flatten(0, 1)[cell]
        destination = (u[:, None] > rows).sum(-1).clamp_max(self.num_vertiports - 1)
        turned_away = self.enqueue(step, new, destination, env_mask, cell=cell)
        return new.sum(-1), turned_away

    def enqueue(
        self,
        step: torch.Tensor,
        new: torch.Tensor,
        destination: torch.Tensor,
        env_mask: torch.Tensor | None = None,
        *,
        cell: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Append ``new`` (B, N) passengers per queue, with ``destination`` listed env-major, vertiport,
        then arrival order (``new.sum()`` entries); those beyond the capacity are turned away.
        ``cell``: each passenger's flat queue index, when the caller has it already.

        Returns the number turned away per env, (B,).
        """
        room = self.capacity - self.count
        accepted = torch.minimum(new, room)
        flat_new = new.flatten()
        if cell is None:
            cell = torch.repeat_interleave(self._cells, flat_new)  # one entry per arriving passenger
        if cell.numel():
            first = flat_new.cumsum(0) - flat_new
            rank = torch.arange(cell.numel(), device=self.device) - first[cell]
            keep = rank < room.flatten()[cell]
            ids = None if self.ledger is None else self.ledger.draw(step, new, cell, destination, keep)[keep]
            cell, rank, destination = cell[keep], rank[keep], destination[keep]
            slot = (self.head.flatten()[cell] + self.count.flatten()[cell] + rank) % self.capacity
            self.destination.view(-1, self.capacity)[cell, slot] = destination.to(self.destination.dtype)
            if ids is not None:
                self.ids.view(-1, self.capacity)[cell, slot] = ids
            arrived_at = step.to(torch.int32).repeat_interleave(self.num_vertiports)[cell]
            self.arrival_step.view(-1, self.capacity)[cell, slot] = arrived_at
        self.count += accepted
        ring = (step % self.patience_steps)[None, :, None].expand(1, -1, self.num_vertiports)
        forgotten = self.recent_arrivals.gather(0, ring)[0]
        if env_mask is not None:
            accepted = torch.where(env_mask[:, None], accepted, forgotten)
        self.recent_total += accepted - forgotten
        self.recent_arrivals.scatter_(0, ring, accepted[None])
        return (new - torch.minimum(new, room)).sum(-1)

    def expire(self) -> torch.Tensor:
        """Remove the passengers who have waited ``patience_steps`` or more; returns how many, (B,)."""
        leaving = (self.count - self.recent_total).clamp_min(0)
        if self.ledger is not None:  # the first ``leaving`` slots from each queue's head
            front = (self._slots - self.head[..., None]) % self.capacity < leaving[..., None]
            self.ledger.give_up(self.ids, front)
        self.head = (self.head + leaving) % self.capacity
        self.count -= leaving
        return leaving.sum(-1)

    def board(self, pad: torch.Tensor, seats: torch.Tensor, standing: torch.Tensor, now: torch.Tensor):
        """FIFO boarding into free seats of aircraft standing on pads, lower agent index first.

        pad (B, J) vertiport index (ignored where not standing), seats (B, J, Λ) destination or
        EMPTY_SEAT, standing (B, J) bool, now (B,) the step; each boarding passenger's wait is counted
        in ``wait_histogram``. Returns (new seats, passengers boarded per env (B,)).
        """
        n, q = self.num_vertiports, self.capacity
        pad = pad.clamp_min(0)
        empty = (seats == EMPTY_SEAT) & standing[..., None]
        free = empty.sum(-1)
        at_pad = torch.nn.functional.one_hot(pad, n) * standing[..., None]  # (B, J, N)
        free_at_pad = free[..., None] * at_pad
        # Seats already claimed at the same pad by lower-indexed aircraft.
        claimed_before = (free_at_pad.cumsum(1) - free_at_pad).gather(2, pad[..., None]).squeeze(-1)
        waiting_here = self.count.gather(1, pad)
        queue_position = claimed_before[..., None] + empty.cumsum(-1) - 1
        boards = empty & (queue_position < waiting_here[..., None])
        slot = (self.head.gather(1, pad)[..., None] + queue_position) % q
        where = (pad[..., None] * q + slot).flatten(1)
        dest = self.destination.view(self.num_envs, n * q).gather(1, where)
        if self.ledger is not None:
            self.ledger.board(self.ids.view(self.num_envs, n * q).gather(1, where).view_as(seats), boards, now)
        seats = torch.where(boards, dest.view_as(seats).long(), seats)
        waited = now[:, None] - self.arrival_step.view(self.num_envs, n * q).gather(1, where)
        bins = waited.clamp(0, self.wait_histogram.shape[1] - 1).long()
        self.wait_histogram.scatter_add_(1, bins, boards.flatten(1).float())
        taken = torch.minimum(free_at_pad.sum(1), self.count)
        self.head = (self.head + taken) % q
        self.count -= taken
        return seats, taken.sum(-1)

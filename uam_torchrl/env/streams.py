"""The simulator's random streams: one generator for the whole batch, or one per equal block of it.

Seeds trained together (``run.py seeds=[...]``) share one batched env, each seed owning a block of
``num_envs / S`` consecutive sub-environments. Each block draws from its own generator, seeded as a
single run's env is, with the same calls on the same shapes: given the same actions, block k
passes through exactly the episodes ``UAMEnv(num_envs=num_envs / S, seed=seeds[k])`` does, and no
block's draws depend on another's.
"""

from __future__ import annotations

from typing import Sequence

import torch


class Streams:
    """``len(seeds)`` generators over ``num_envs`` sub-environments in equal consecutive blocks."""

    def __init__(self, num_envs: int, seeds: Sequence[int], device: torch.device):
        if not seeds:
            raise ValueError("seeds = [] is not allowed; expected at least one seed")
        if num_envs % len(seeds):
            raise ValueError(
                f"num_envs = {num_envs} is not allowed with {len(seeds)} seeds: every seed needs the same "
                f"number of sub-environments; expected a multiple of {len(seeds)}"
            )
        self.block = num_envs // len(seeds)
        self.generators = [torch.Generator(device=device) for _ in seeds]
        self.device = device
        self.manual_seed(seeds)

    @classmethod
    def of(cls, source: "Streams | torch.Generator") -> "Streams":
        """``source`` as streams: itself, or one generator as the stream of the whole batch."""
        if isinstance(source, Streams):
            return source
        streams = cls.__new__(cls)
        streams.generators, streams.device, streams.block = [source], source.device, None
        return streams

    @property
    def count(self) -> int:
        return len(self.generators)

    def manual_seed(self, seeds: Sequence[int]) -> None:
        for generator, seed in zip(self.generators, seeds, strict=True):
            generator.manual_seed(int(seed) % (2**63))

    def get_state(self) -> list[torch.Tensor]:
        return [g.get_state() for g in self.generators]

    def set_state(self, states: Sequence[torch.Tensor]) -> None:
        if len(states) != self.count:
            raise ValueError(f"{len(states)} random-stream states given for an env of {self.count} seeds")
        for generator, state in zip(self.generators, states):
            generator.set_state(state)

    def _blocks(self, tensor: torch.Tensor) -> list[torch.Tensor]:
        return list(tensor.split(self.block))

    def poisson(self, rate: torch.Tensor) -> torch.Tensor:
        """Poisson draws of ``rate`` (num_envs, ...), each block from its own stream."""
        if self.count == 1:
            return torch.poisson(rate, generator=self.generators[0])
        return torch.cat([torch.poisson(part, generator=g) for part, g in zip(self._blocks(rate), self.generators)])

    def randint(self, high: int, shape: tuple[int, ...]) -> torch.Tensor:
        """Integers in [0, high) of ``shape`` (num_envs, ...), each block from its own stream."""
        if self.count == 1:
            return torch.randint(high, shape, generator=self.generators[0], device=self.device)
        part = (self.block, *shape[1:])
        return torch.cat([torch.randint(high, part, generator=g, device=self.device) for g in self.generators])

    def rand_per_env(self, counts: torch.Tensor, *, total: int) -> torch.Tensor:
        """``total`` uniform draws listed env-major, ``counts[b]`` of them for sub-environment b:
        block k's draws come from stream k (one call per block, as a single run draws its batch's)."""
        if self.count == 1:
            return torch.rand(total, generator=self.generators[0], device=self.device)
        per_block = counts.view(self.count, -1).sum(-1).tolist()
        return torch.cat(
            [torch.rand(int(n), generator=g, device=self.device) for n, g in zip(per_block, self.generators)]
        )

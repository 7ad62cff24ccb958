"""Table IV's choices that every network here shares (TorchRL's MLP would default to Tanh)."""

from __future__ import annotations

from torch import nn

ACTIVATION: type[nn.Module] = nn.ReLU  # Table IV: every hidden layer of actors and critics

"""Cooperative multi-agent RL for city-wide urban air mobility, on TorchRL (after Park et al., 2023)."""

__version__ = "0.1.0"

"""Means with 95 % confidence intervals over seeds (Student's t; no SciPy needed)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Two-sided 95 % critical values of Student's t by degrees of freedom (1..30); 1.96 beyond.
_T_975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
          2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
          2.045, 2.042)


def t_critical_95(dof: int) -> float:
    if dof < 1:
        raise ValueError(f"degrees of freedom = {dof!r} is not allowed; expected >= 1")
    return _T_975[dof - 1] if dof <= len(_T_975) else 1.96


@dataclass(frozen=True)
class Estimate:
    """Mean of per-seed values and the half-width of its 95 % CI (None with fewer than 2 values)."""

    mean: float
    half_width: float | None
    n: int

    @classmethod
    def of(cls, values) -> "Estimate":
        values = np.asarray(values, dtype=float)
        values = values[np.isfinite(values)]
        if values.size == 0:
            return cls(math.nan, None, 0)
        if values.size == 1:
            return cls(float(values[0]), None, 1)
        sem = values.std(ddof=1) / math.sqrt(values.size)
        return cls(float(values.mean()), float(t_critical_95(values.size - 1) * sem), int(values.size))

    def format(self, digits: int = 2) -> str:
        if self.n == 0:
            return "–"
        if self.half_width is None:
            return f"{self.mean:.{digits}f} (1 seed)"
        return f"{self.mean:.{digits}f} ± {self.half_width:.{digits}f}"

    @property
    def low(self) -> float:
        return self.mean - (self.half_width or 0.0)

    @property
    def high(self) -> float:
        return self.mean + (self.half_width or 0.0)


def mean_ci_curve(curves: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pointwise mean and 95 % CI band of equally long curves (one per seed), cut to the shortest."""
    length = min(len(c) for c in curves)
    stack = np.stack([np.asarray(c[:length], dtype=float) for c in curves])
    mean = stack.mean(0)
    if len(curves) < 2:
        return mean, mean, mean
    half = t_critical_95(len(curves) - 1) * stack.std(0, ddof=1) / math.sqrt(len(curves))
    return mean, mean - half, mean + half


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    window = max(1, min(window, len(values)))
    kernel = np.ones(window) / window
    padded = np.concatenate([np.full(window - 1, values[0]), values]) if len(values) else values
    return np.convolve(padded, kernel, mode="valid")

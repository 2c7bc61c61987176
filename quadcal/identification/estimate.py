"""An estimate and its 95 % interval, and the ways this package forms intervals.

- A variance estimated with ν degrees of freedom: ν σ̂²/σ² ~ χ²(ν), so σ² lies in
  [ν σ̂²/χ²_{0.975}(ν), ν σ̂²/χ²_{0.025}(ν)] with 95 % probability.
- A least-squares coefficient: value ± t_{0.975}(ν) · standard error, ν the residual degrees of freedom.
- A statistical interval widened by systematic shifts (with_systematic).
"""

from __future__ import annotations

from dataclasses import dataclass

from scipy import stats

LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A fitted value and its 95 % interval (lo ≤ value ≤ hi), in the unit the holder's name states."""

    value: float
    lo: float
    hi: float

    def contains(self, x: float) -> bool:
        return self.lo <= x <= self.hi

    def scaled(self, factor: float) -> "Estimate":
        """The same estimate times a positive factor (a unit conversion)."""
        return Estimate(self.value * factor, self.lo * factor, self.hi * factor)

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "lo": self.lo, "hi": self.hi}


def with_systematic(estimate: Estimate, *shifts: float) -> Estimate:
    """The estimate with its interval's half-widths h (each side) grown to √(h² + Σ δ²): δ the shifts of the value
    under analysis choices the data do not fix, treated as independent errors of that size."""
    extra = sum(d * d for d in shifts)
    lo = estimate.value - (max(estimate.value - estimate.lo, 0.0) ** 2 + extra) ** 0.5
    hi = estimate.value + (max(estimate.hi - estimate.value, 0.0) ** 2 + extra) ** 0.5
    return Estimate(estimate.value, lo, hi)


def variance_interval(variance: float, dof: float) -> tuple[float, float]:
    """95 % interval of a variance estimated with `dof` (> 0) degrees of freedom (chi-square)."""
    tail = (1.0 - LEVEL) / 2.0
    return dof * variance / stats.chi2.ppf(1.0 - tail, dof), dof * variance / stats.chi2.ppf(tail, dof)


def std_estimate(variance: float, dof: float) -> Estimate:
    """A standard deviation √σ̂² with the square roots of the variance's chi-square interval."""
    lo, hi = variance_interval(variance, dof)
    return Estimate(max(variance, 0.0) ** 0.5, max(lo, 0.0) ** 0.5, max(hi, 0.0) ** 0.5)


def t_estimate(value: float, standard_error: float, dof: float) -> Estimate:
    """value ± t_{0.975}(dof) · standard_error (a normal quantile for dof = inf)."""
    q = stats.norm.ppf(0.5 + LEVEL / 2.0) if dof == float("inf") else stats.t.ppf(0.5 + LEVEL / 2.0, dof)
    return Estimate(value, value - q * standard_error, value + q * standard_error)

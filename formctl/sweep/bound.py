"""The predicted bound of a sweep: `formctl.plant.mu_bound` of its base scenario, or a curve of it
along a second axis (`formctl.stability`, docs/explanation/stability.md); for the integral law's
k_i,
`formctl.plant.ki_bound` (docs/explanation/laws.md)."""

from __future__ import annotations

import numpy as np

from formctl.errors import InputError
from formctl.plant import ki_bound, mu_bound
from formctl.scenario import scenario_with
from formctl.sweep.spec import SweepSpec


def predicted_bound(spec: SweepSpec) -> dict[str, float | None] | None:
    """{"controller.mu": μ_min} for sweeps of μ: `mu_bound` of the base scenario; μ_min None
    when no μ works (the disturbance's peak |m| leaves |Θ| no room inside its limit).
    {"controller.ki": k_i*} for sweeps of k_i with the integral law: `ki_bound` of the base, an
    upper bound."""
    if "controller.ki" in spec.params and spec.base.controller.law == "integral":
        return {"controller.ki": float(ki_bound(spec.base))}
    if "controller.mu" not in spec.params:
        return None
    bound = float(mu_bound(spec.base))
    return {"controller.mu": bound if np.isfinite(bound) else None}


def predicted_curve(spec: SweepSpec) -> list[tuple[float, float]] | None:
    """For μ × one other axis (dt, τ, a plant term, the noise, the disturbance scale, …):
    (other value, μ_min) pairs, `mu_bound` of the base with that value, one per value."""
    if len(spec.params) != 2 or "controller.mu" not in spec.params:
        return None
    other = next(p for p in spec.params if p != "controller.mu")
    curve = []
    for v in spec.grid[other]:
        try:
            bound = mu_bound(scenario_with(spec.base, {other: v}))
        except (InputError, TypeError, ValueError):  # an axis that is not a number: no curve
            return None
        if np.isfinite(bound):  # where no μ works there is no bound to draw
            curve.append((float(v), bound))
    return curve

"""The scenario's controller section: the control law (6), the adaptive contour (12) and the
differentiator that estimates ẋ for it."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    Field,
    PositiveFloat,
    field_validator,
    model_validator,
)

from formctl.scenario.base import Model as _Model
from formctl.scenario.base import at_least as _at_least
from formctl.scenario.plant import MAX_DELAY


class DifferentiatorConfig(_Model):
    """Filtered differentiator that estimates ẋ from measured poses (the paper's eq. 12 needs ẋ)."""

    kind: Literal["difference", "lowpass", "tracking"] = Field(
        "lowpass",
        description="difference: backward difference; lowpass: difference + first-order filter "
        "with time constant tau; tracking: second-order critically damped tracking filter with "
        "time constant tau",
    )
    tau: float = Field(0.03, ge=1e-6, le=1e3, description="filter time constant [s], 1 µs-1000 s")


#: A delay the predictor assumes [s], within the plant's bound.
Delay = Annotated[float, Field(ge=0.0, le=MAX_DELAY)]


class ControllerConfig(_Model):
    """The control law (6) with the adaptive contour (12)."""

    A: list[float] | list[list[float]] = Field(
        default_factory=lambda: [0.5, 0.5, 1.5],
        description="gain matrix of F = A(x_r - x): 3 diagonal values or a 3x3 matrix [1/s]",
    )
    mu: Annotated[PositiveFloat, AfterValidator(_at_least(1e-9, "s"))] = Field(
        0.05,
        le=1e3,
        description="small parameter of the fast contour (12) [s]; 1 ns-1000 s (1/mu is a gain)",
    )
    law: Literal["adaptive", "integral", "none"] = Field(
        "adaptive",
        description="what compensates m in the law (6): adaptive, the tuned vector Theta of "
        "(12); integral, integral action on the feedback part of F per body channel (v, omega) "
        "with gain ki; none, neither (the baseline)",
    )
    ki: float = Field(
        30.0,
        ge=0.0,
        le=1e6,
        description="law integral: gain of the integral action [1/s^2]; u gains "
        "ki * integral of f^T(x)(x_r - x) dt",
    )
    adaptive: bool = Field(
        True,
        exclude=True,
        description="false is the alias of law: none (the baseline without Theta); true "
        "leaves law as it is",
    )
    feedforward: bool = Field(
        True,
        description="add the reference velocity to F and steer the heading toward the desired "
        "planar velocity; false keeps the paper's literal F = A(x_r - x)",
    )
    differentiator: DifferentiatorConfig = Field(default_factory=DifferentiatorConfig)
    theta_limit: tuple[
        Annotated[float, Field(gt=0, le=1e6)], Annotated[float, Field(gt=0, le=1e6)]
    ] = Field(
        (0.5, 10.0),
        description="|Theta| beyond which the fast contour counts as diverged [m/s, rad/s]",
    )
    diverge_error: PositiveFloat = Field(
        1.0, le=1e4, description="tracking error beyond which a variant counts as diverged [m]"
    )
    predict: bool = Field(
        False,
        description="latency compensation (beyond the paper): carry the measured pose forward "
        "over plant.command_delay + plant.pose_delay with the commands already sent (a Smith "
        "predictor) before the law (6) and the tuning law (12) use it, the law's reference "
        "carried ahead over plant.command_delay to the same time",
    )
    predict_delay: tuple[Delay, Delay] | None = Field(
        None,
        description="predict: the [command, pose] delays the predictor assumes [s]; default "
        "plant.command_delay and plant.pose_delay (set it to judge a predictor whose "
        "delays are wrong: the real camera slower than the file says)",
    )

    @model_validator(mode="after")
    def _law_alias(self) -> ControllerConfig:
        """``adaptive: false`` names the baseline; ``adaptive`` then says whether Θ is in (6)."""
        if not self.adaptive and self.law == "adaptive":
            self.law = "none"
        self.adaptive = self.law == "adaptive"
        return self

    @field_validator("A")
    @classmethod
    def _A_shape(cls, value: Any) -> Any:
        flat = [a for r in value for a in (r if isinstance(r, list) else [r])]
        if any(abs(a) > 1e3 for a in flat):
            raise ValueError("gains must lie within ±1000 1/s")
        if len(value) == 3 and all(isinstance(a, float | int) for a in value):
            return value
        if len(value) == 3 and all(isinstance(r, list) and len(r) == 3 for r in value):
            return value
        raise ValueError("expected 3 diagonal values or a 3x3 matrix")

    def A_matrix(self) -> list[list[float]]:
        """A as a 3×3 nested list."""
        if isinstance(self.A[0], list):
            return [[float(x) for x in r] for r in self.A]
        d = [float(a) for a in self.A]
        return [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]

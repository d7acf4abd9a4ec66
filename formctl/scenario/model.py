"""The scenario model: one experiment with its sections, loading (YAML with file:line errors and
dotted overrides ``--set controller.mu=0.1``, both in `formctl.scenario.source`), dumping and the
JSON Schema export.

Every default of formctl lives in the models of this package. Units are SI throughout: metres,
seconds, radians, hertz; wheel speeds in motor steps per second.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, model_validator

from formctl.scenario.base import Model as _Model
from formctl.scenario.controller import ControllerConfig
from formctl.scenario.disturbance import DisturbanceConfig
from formctl.scenario.drive import DriveConfig
from formctl.scenario.physics import PhysicsConfig
from formctl.scenario.plant import PlantConfig
from formctl.scenario.sections import (
    CriteriaConfig,
    EvaluateConfig,
    FormationConfig,
    RobotConfig,
    SensingConfig,
    TimeConfig,
    TrajectoryConfig,
)
from formctl.scenario.source import ScenarioSource
from formctl.scenario.tracking import TrackingConfig

_DEFAULT_ROBOT = RobotConfig()


class Scenario(_Model):
    """One experiment: trajectory, formation, robots, disturbances, controller, criteria."""

    name: str = Field("scenario", max_length=100, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the pose noise generator")
    description: str = Field("", max_length=10_000)
    time: TimeConfig = Field(default_factory=TimeConfig)
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    formation: FormationConfig = Field(default_factory=FormationConfig)
    robots: list[RobotConfig] = Field(
        default_factory=list,
        max_length=1000,
        description="per-robot entries by index; missing ones use defaults",
    )
    disturbance: DisturbanceConfig = Field(default_factory=DisturbanceConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    sensing: SensingConfig = Field(default_factory=SensingConfig)
    criteria: CriteriaConfig = Field(default_factory=CriteriaConfig)
    evaluate: EvaluateConfig = Field(default_factory=EvaluateConfig)
    plant: PlantConfig = Field(default_factory=PlantConfig)
    drive: DriveConfig = Field(default_factory=DriveConfig)
    physics: PhysicsConfig = Field(default_factory=PhysicsConfig)
    tracking: TrackingConfig = Field(default_factory=TrackingConfig)

    @model_validator(mode="after")
    def _per_robot_lengths(self) -> Scenario:
        n = self.formation.robots
        if len(self.robots) > n:
            raise ValueError(f"robots: {len(self.robots)} entries for {n} robots")
        k = len(self.disturbance.robots)
        if k not in (0, 1, n):
            raise ValueError(
                f"disturbance.robots: {k} entries for {n} robots (give 1 for all, or {n})"
            )
        for name in ("efficiency", "slip"):
            k = len(getattr(self.plant, name))
            if k not in (0, 1, n):
                raise ValueError(
                    f"plant.{name}: {k} entries for {n} robots (give 1 for all, or {n})"
                )
        return self

    @model_validator(mode="after")
    def _physics_lengths(self) -> Scenario:
        n, k = self.formation.robots, len(self.physics.robots)
        if k not in (0, 1, n):
            raise ValueError(f"physics.robots: {k} entries for {n} robots (give 1 for all, or {n})")
        cargo = self.physics.cargo
        if cargo is not None and not -n <= cargo.robot < n:
            raise ValueError(f"physics.cargo.robot: {cargo.robot} is not one of {n} robots")
        return self

    def robot(self, i: int) -> RobotConfig:
        """Robot i's configuration (defaults where the file lists none: one instance for all,
        as scenarios are never changed in place; a batch asks 21 times a robot)."""
        return self.robots[i] if i < len(self.robots) else _DEFAULT_ROBOT


# --------------------------------------------------------------------------------------------
# Loading, dumping, schema


def load_scenario(path: str | Path | None = None, overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario file (``None``: the built-in defaults)."""
    src = (
        ScenarioSource.from_file(path) if path is not None else ScenarioSource({}, "<defaults>", {})
    )
    for assignment in overrides or []:
        src.override(assignment)
    return src.validate(Scenario)


def dump_scenario(s: Scenario) -> str:
    """The resolved scenario as YAML (every field, defaults included)."""
    return yaml.safe_dump(s.model_dump(mode="json"), sort_keys=False, default_flow_style=None)


def json_schema() -> dict[str, Any]:
    """JSON Schema of the scenario format, for editors."""
    schema = Scenario.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "formctl scenario"
    return schema

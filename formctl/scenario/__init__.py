"""Scenario files: the pydantic model of one experiment (every default of formctl), the bounded
YAML reader, sources with ``--set`` overrides, scenarios with fields replaced, dumping and the
JSON Schema export.

A problem in a file is reported as ``scenarios/x.yaml:12: controller.mu: Input should be greater
than 0``: the file, the line of the offending key, the dotted field path and the message. Unknown
keys are rejected (``extra="forbid"``) with a "did you mean" when a field name is close.

Modules: `model` (the `Scenario` and its loading), `sections`, `controller`, `disturbance`,
`plant`, `drive`, `physics`, `tracking` (the sections), `base` (the shared model and bounds),
`reader` (bounded YAML with lines), `source` (a file's mapping and its overrides), `overrides`
(`scenario_with`: a scenario with dotted fields replaced).
"""

from formctl.scenario.controller import ControllerConfig, DifferentiatorConfig
from formctl.scenario.disturbance import (
    ChannelDisturbance,
    DisturbanceConfig,
    Harmonic,
    Ramp,
    RobotDisturbance,
    Step,
)
from formctl.scenario.drive import DriveConfig
from formctl.scenario.model import Scenario, dump_scenario, json_schema, load_scenario
from formctl.scenario.overrides import scenario_with, scenario_with_checked
from formctl.scenario.physics import CargoConfig, FrictionPatch, PhysicsConfig, PhysicsRobot
from formctl.scenario.plant import PlantConfig, RobotEfficiency
from formctl.scenario.reader import parse_yaml_value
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
from formctl.scenario.tracking import ARUCO_DICTIONARIES, TrackingAnchor, TrackingConfig

__all__ = [
    "ARUCO_DICTIONARIES",
    "CargoConfig",
    "ChannelDisturbance",
    "ControllerConfig",
    "CriteriaConfig",
    "DifferentiatorConfig",
    "DisturbanceConfig",
    "DriveConfig",
    "EvaluateConfig",
    "FormationConfig",
    "FrictionPatch",
    "Harmonic",
    "PhysicsConfig",
    "PhysicsRobot",
    "PlantConfig",
    "Ramp",
    "RobotConfig",
    "RobotDisturbance",
    "RobotEfficiency",
    "Scenario",
    "ScenarioSource",
    "SensingConfig",
    "Step",
    "TimeConfig",
    "TrackingAnchor",
    "TrackingConfig",
    "TrajectoryConfig",
    "dump_scenario",
    "json_schema",
    "load_scenario",
    "parse_yaml_value",
    "scenario_with",
    "scenario_with_checked",
]

"""Named scenarios (a registry, as dm_control's suite) and scenario files."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType

from dmfftc.errors import UnknownNameError
from dmfftc.scenario.config import ControllerConfig, EstimatorConfig, ScenarioConfig
from dmfftc.scenario.experiments import EXPERIMENT_SCENARIOS
from dmfftc.scenario.extra import EXTRA_SCENARIOS
from dmfftc.scenario.loader import load_scenario_file, scenario_from_dict
from dmfftc.scenario.paper import PAPER_SCENARIOS

__all__ = [
    "SCENARIOS",
    "ControllerConfig",
    "EstimatorConfig",
    "ScenarioConfig",
    "available_scenarios",
    "get_scenario",
    "load_scenario",
    "load_scenario_file",
    "scenario_from_dict",
]

SCENARIOS: Mapping[str, Callable[[], ScenarioConfig]] = MappingProxyType(
    {**PAPER_SCENARIOS, **EXTRA_SCENARIOS, **EXPERIMENT_SCENARIOS}
)


def available_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(SCENARIOS)


def get_scenario(name: str) -> ScenarioConfig:
    """A built-in scenario by name (``paper-A`` ... ``paper-G``)."""
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise UnknownNameError(
            f"scenario '{name}' is unknown; valid: {', '.join(available_scenarios())} "
            f"(or the path of a .toml scenario file)"
        ) from None


def load_scenario(name_or_path: str | Path) -> ScenarioConfig:
    """A built-in scenario by name, or a scenario file by path (``*.toml``)."""
    s = str(name_or_path)
    if s in SCENARIOS:
        return SCENARIOS[s]()
    if s.endswith(".toml") or Path(s).is_file():
        return load_scenario_file(s)
    return get_scenario(s)

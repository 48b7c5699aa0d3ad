"""Simulation scenarios as TOML files, validated with pydantic (unknown keys are errors).

See :mod:`gpcpid.scenarios.schema` for the schema and ``docs/simulator.md`` for an example.
"""

from gpcpid.scenarios.schema import (
    Scenario,
    build_simulation,
    design_plant,
    load_scenario,
    parse_scenario,
    perturbed_plant,
)

__all__ = ["Scenario", "build_simulation", "design_plant", "load_scenario", "parse_scenario",
           "perturbed_plant"]

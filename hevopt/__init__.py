"""hevopt: controller design workbench for engine start-stop vibration of power-split hybrids.

The public API is re-exported here lazily, so ``import hevopt`` (and the CLI's start-up) stays
light; heavy modules load on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from .version import __version__

_EXPORTS: dict[str, str] = {
    # errors
    "HevoptError": "hevopt.errors",
    "ProblemError": "hevopt.errors",
    "NoSolutionError": "hevopt.errors",
    # parameters and problems
    "VehicleParams": "hevopt.params",
    "TwoMassParams": "hevopt.params",
    "load_vehicle": "hevopt.params",
    "Problem": "hevopt.problem",
    "load_problem": "hevopt.problem",
    # solving
    "solve": "hevopt.api",
    # analysis
    "resonance_peak": "hevopt.analysis",
    "two_mass_poles": "hevopt.analysis",
    "chain_modes": "hevopt.analysis",
    # gain tuning
    "Requirements": "hevopt.tuning",
    "feasible_interval": "hevopt.tuning",
    "tune_gain": "hevopt.tuning",
    "regional_state_feedback": "hevopt.lmi",
    "parameter_locus": "hevopt.rootlocus",
    # events
    "EventSpec": "hevopt.simulate",
    "PlantPerturbation": "hevopt.simulate",
    "Strategy": "hevopt.strategies",
    "event_setup": "hevopt.simulate",
    "run_event": "hevopt.simulate",
    # gains and other runtimes
    "load_gains": "hevopt.gains",
    "GainController": "hevopt.runtime",
    "export_c": "hevopt.codegen",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'hevopt' has no attribute {name!r}") from None
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

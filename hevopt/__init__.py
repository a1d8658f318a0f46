"""hevopt: controller design workbench for engine start-stop vibration of power-split hybrids.

The public API is re-exported here lazily, so ``import hevopt`` (and the CLI's start-up) stays
light; heavy modules load on first use. Type checkers read the same names from the
``TYPE_CHECKING`` imports below (tests/test_api.py checks the two lists agree).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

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
    "reference_vehicle": "hevopt.api",
    "Problem": "hevopt.problem",
    "ProblemContext": "hevopt.problem",
    "load_problem": "hevopt.problem",
    "problem_from_dict": "hevopt.problem",
    # solving, and what solve() returns (by kind)
    "solve": "hevopt.api",
    "read_result": "hevopt.api",
    "Status": "hevopt.records",
    "AnalysisResult": "hevopt.kinds.analysis",
    "TuningResult": "hevopt.kinds.tuning",
    "EventResult": "hevopt.kinds.event",
    "OCPResult": "hevopt.kinds.ocp",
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
    "EventSetup": "hevopt.simulate",
    "EventRun": "hevopt.simulate",
    # the torque OCP
    "TorqueOCP": "hevopt.ocp",
    "Transcription": "hevopt.ocp",
    "OCPLimits": "hevopt.ocp",
    "OCPWeights": "hevopt.ocp",
    "OCPSolution": "hevopt.ocp",
    "solve_event_ocp": "hevopt.ocp",
    # gains and other runtimes
    "load_gains": "hevopt.gains",
    "GainController": "hevopt.runtime",
    "EstimatedController": "hevopt.runtime",
    "export_c": "hevopt.codegen",
}

__all__ = ["__version__", *sorted(_EXPORTS)]

if TYPE_CHECKING:  # the same names as _EXPORTS, for mypy and pyright (``X as X``: an explicit
    # re-export, also under mypy --strict); never run
    from .analysis import chain_modes as chain_modes
    from .analysis import resonance_peak as resonance_peak
    from .analysis import two_mass_poles as two_mass_poles
    from .api import read_result as read_result
    from .api import reference_vehicle as reference_vehicle
    from .api import solve as solve
    from .codegen import export_c as export_c
    from .errors import HevoptError as HevoptError
    from .errors import NoSolutionError as NoSolutionError
    from .errors import ProblemError as ProblemError
    from .gains import load_gains as load_gains
    from .kinds.analysis import AnalysisResult as AnalysisResult
    from .kinds.event import EventResult as EventResult
    from .kinds.ocp import OCPResult as OCPResult
    from .kinds.tuning import TuningResult as TuningResult
    from .lmi import regional_state_feedback as regional_state_feedback
    from .ocp import OCPLimits as OCPLimits
    from .ocp import OCPSolution as OCPSolution
    from .ocp import OCPWeights as OCPWeights
    from .ocp import TorqueOCP as TorqueOCP
    from .ocp import Transcription as Transcription
    from .ocp import solve_event_ocp as solve_event_ocp
    from .params import TwoMassParams as TwoMassParams
    from .params import VehicleParams as VehicleParams
    from .params import load_vehicle as load_vehicle
    from .problem import Problem as Problem
    from .problem import ProblemContext as ProblemContext
    from .problem import load_problem as load_problem
    from .problem import problem_from_dict as problem_from_dict
    from .records import Status as Status
    from .rootlocus import parameter_locus as parameter_locus
    from .runtime import EstimatedController as EstimatedController
    from .runtime import GainController as GainController
    from .simulate import EventRun as EventRun
    from .simulate import EventSetup as EventSetup
    from .simulate import EventSpec as EventSpec
    from .simulate import PlantPerturbation as PlantPerturbation
    from .simulate import event_setup as event_setup
    from .simulate import run_event as run_event
    from .strategies import Strategy as Strategy
    from .tuning import Requirements as Requirements
    from .tuning import feasible_interval as feasible_interval
    from .tuning import tune_gain as tune_gain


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

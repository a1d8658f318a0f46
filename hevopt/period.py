"""One controller period of an event simulation: the plant integrated over a control period
(RK4 substeps) with the 1 kHz controller's command held, as a CasADi function that
:func:`hevopt.simulate.event_simulator` chains with ``mapaccum``.

On the vehicle plant the period is compiled to C (:mod:`hevopt.jitcache`) once for every
vehicle of one sparsity pattern, the model's numbers an input bound afterwards: its matrix
products then cost several times less than in CasADi's virtual machine, the numbers are the
same to the last bit (tested), and a study's variants share one library. The torsional
chain's period stays in the virtual machine (fast enough, and nothing to compile on a first
run).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca

from .controller import CTRL_PARAMS, SCHEDULE, event_controller
from .numerics import rk4_step
from .plant import (
    DRIVELINE,
    PLANT_OUTPUTS,
    PlantConfig,
    VehicleLinearModel,
    VehicleModelPattern,
    vehicle_event_plant_generic,
)

__all__: list[str] = []


@lru_cache(maxsize=32)
def _period_function(cylinders: int, substeps: int, delay: int,
                     plant_config: PlantConfig = DRIVELINE,
                     model: VehicleLinearModel | None = None) -> ca.Function:
    if plant_config.is_vehicle and model is not None:
        compiled = _compiled_vehicle_period(cylinders, substeps, delay, plant_config,
                                            model.pattern)
        if compiled is not None:
            return _bind_model(compiled, model)
    return _period_expr(plant_config.function(cylinders, model), cylinders, substeps, delay,
                        plant_config)


def _period_expr(plant: ca.Function, cylinders: int, substeps: int, delay: int,
                 plant_config: PlantConfig, extra: tuple[ca.SX, ...] = ()) -> ca.Function:
    """One controller period around ``plant`` (``extra``: the plant's inputs after ``p``,
    which become the period function's last inputs)."""
    ctrl = event_controller(cylinders)
    nx = len(plant_config.states())
    z = ca.SX.sym("z", nx + 3)
    s = ca.SX.sym("sched", len(SCHEDULE))
    w = ca.SX.sym("w", 2)
    p = ca.SX.sym("p", len(plant_config.params()))
    cp = ca.SX.sym("cp", len(CTRL_PARAMS))
    Ts = cp[CTRL_PARAMS.index("Ts")]
    x, u_app, integ = z[:nx], z[nx:nx + 2], z[nx + 2]
    y = plant(x, u_app, w, p, *extra)[1]
    # the controller reads the driveline plant's outputs, which every plant has first
    u_new, integ_next, clog = ctrl(y[:len(PLANT_OUTPUTS)], u_app, integ, s, cp)
    u_used = u_app if delay == 1 else u_new
    h = Ts / substeps
    x_next = rk4_step(plant, x, [u_used, w, p, *extra], h, substeps)
    z_next = ca.vertcat(x_next, u_new, integ_next)
    ny = len(PLANT_OUTPUTS)
    log = ca.vertcat(y[:ny], u_used, clog, y[ny:])  # LOG_NAMES first on every plant
    names = ["z", "sched", "w", "p", "cp", *(f"m{i}" if i else "m" for i in range(len(extra)))]
    return ca.Function("event_period", [z, s, w, p, cp, *extra], [z_next, log],
                       names, ["z_next", "log"])


@lru_cache(maxsize=8)
def _compiled_vehicle_period(cylinders: int, substeps: int, delay: int,
                             plant_config: PlantConfig, pattern: VehicleModelPattern
                             ) -> ca.Function | None:
    """The vehicle plant's period with its model's numbers as an input, compiled to C once for
    every vehicle of one sparsity pattern and cached on disk (:mod:`hevopt.jitcache`): a
    step of the vehicle plant is then several times faster than in CasADi's virtual machine,
    and a study's variants share one library. ``None`` when nothing can be compiled (the
    virtual machine then evaluates the period with the model's numbers as constants)."""
    from .jitcache import compile_functions

    m = ca.SX.sym("m", pattern.count)
    generic = vehicle_event_plant_generic(cylinders, plant_config.fixed, pattern)
    fn = _period_expr(generic, cylinders, substeps, delay, plant_config, (m,))
    (out,), note = compile_functions([fn])
    return None if note.startswith("off") else out


def _bind_model(compiled: ca.Function, model: VehicleLinearModel) -> ca.Function:
    """``compiled`` with the model's numbers bound: the period function's signature."""
    args = [ca.MX.sym(compiled.name_in(i), compiled.sparsity_in(i)) for i in range(5)]
    m = ca.DM(model.nonzeros(model.pattern))
    return ca.Function("event_period", args, compiled(*args, m),
                       ["z", "sched", "w", "p", "cp"], ["z_next", "log"])

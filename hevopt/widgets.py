"""Interactive tuning of the relative-speed feedback gain f in Jupyter.

Two layers, so the logic is testable without a browser:

* :class:`TuningSession` computes everything the panel shows for a :class:`TuningState`
  (gain, requirements, uncertain parameters), caching each piece by what it depends on: the
  root locus and the open-loop Bode by the plant alone, the feasible interval by the plant and
  the requirements, the start event's baseline by the plant; moving f recomputes only the
  closed-loop pieces.
* :class:`TuningPanel` lays ipywidgets controls beside one matplotlib figure (root locus with
  the requirement contours and the feasible interval, open/closed-loop Bode, G_a step response
  with its bounds, the start event's body acceleration) and updates the lines' data in place.

``TuningPanel.redraw_times_s`` records how long each redraw took (target < 150 ms).
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import two_mass_gain
from .errors import NoSolutionError
from .params import TwoMassParams, VehicleParams
from .problem import Problem, load_problem

__all__ = ["OcpPanel", "TuningPanel", "TuningSession", "TuningState", "blit_background", "blit_png"]

_FREQ_HZ = np.geomspace(0.5, 40.0, 300)


@dataclass(frozen=True)
class TuningState:
    """What the controls set.

    Attributes
    ----------
    f
        Relative-speed feedback gain (N m s/rad).
    max_overshoot
        Overshoot requirement (fraction).
    max_settling_time_s
        Settling-time requirement, 2 % (s).
    mass_scale, k_b_scale, c_b_scale
        Factors on the vehicle mass, the driveline stiffness k_b (half-shafts and tyres together)
        and its damping c_b: the plant the gain is tried on.
    """

    f: float = 150.0
    max_overshoot: float = 0.05
    max_settling_time_s: float = 0.25
    mass_scale: float = 1.0
    k_b_scale: float = 1.0
    c_b_scale: float = 1.0

    @property
    def plant_key(self) -> tuple[float, float, float]:
        return (self.mass_scale, self.k_b_scale, self.c_b_scale)


class TuningSession:
    """The computations behind the panel, cached by what each depends on.

    Parameters
    ----------
    vehicle
        The nominal vehicle.
    event_problem
        An ``event`` or ``compare`` problem file whose ``start`` event is simulated with the gain
        (``None``: no event view).
    """

    def __init__(self, vehicle: VehicleParams, event_problem: str | Path | None = None) -> None:
        self.vehicle = vehicle
        self.nominal = TwoMassParams.from_vehicle(vehicle)
        self._event_problem: Problem | None = (
            load_problem(event_problem) if event_problem is not None else None)
        # Per-instance caches (functools caches on methods would hold self forever).
        self.plant = lru_cache(maxsize=16)(self._plant)
        self.locus = lru_cache(maxsize=16)(self._locus)
        self.open_bode = lru_cache(maxsize=16)(self._open_bode)
        self.interval = lru_cache(maxsize=64)(self._interval)
        self.event_setup = lru_cache(maxsize=1)(self._event_setup)
        self.event_baseline = lru_cache(maxsize=16)(self._event_baseline)
        self.event_with_gain = lru_cache(maxsize=64)(self._event_with_gain)

    @classmethod
    def from_files(cls, vehicle: str | Path, event_problem: str | Path | None = None
                   ) -> TuningSession:
        from .params import load_vehicle

        return cls(load_vehicle(vehicle), event_problem)

    # -- plant-only pieces --------------------------------------------------------------------
    def _plant(self, key: tuple[float, float, float]) -> TwoMassParams:
        mass, kb, cb = key
        j = self.vehicle.inertia
        J_b = mass * j.mass_kg * j.wheel_radius_m**2 + j.J_Ti
        return replace(self.nominal, J_b=J_b, k_b=self.nominal.k_b * kb, c_b=self.nominal.c_b * cb)

    def _locus(self, key: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Elastic poles against f (the two-mass root locus of Fig. 22): ``(f, poles[n, 2])``."""
        from .tuning import elastic_poly

        ep = elastic_poly(self.plant(key))
        f_crit = ep.f_of(2 * ep.wn)  # critical damping
        fs = np.concatenate([np.linspace(0.0, f_crit, 200), np.geomspace(f_crit * 1.001,
                                                                           f_crit * 6, 100)])
        return fs, np.array([ep.poles(float(f)) for f in fs])

    def _open_bode(self, key: tuple[float, float, float]) -> np.ndarray:
        return two_mass_gain(self.plant(key), 0.0, _FREQ_HZ)

    def _interval(self, key: tuple[float, float, float], mp: float, ts: float
                  ) -> tuple[float, float] | str:
        """Feasible interval of f, or the reason there is none."""
        from .tuning import Requirements, feasible_interval

        try:
            iv = feasible_interval([("plant", self.plant(key))], Requirements(mp, ts))
        except NoSolutionError as exc:
            return str(exc)
        return (iv.f_min, iv.f_max)

    # -- closed-loop pieces -------------------------------------------------------------------
    def closed_bode(self, state: TuningState) -> np.ndarray:
        return two_mass_gain(self.plant(state.plant_key), state.f, _FREQ_HZ)

    def step(self, state: TuningState) -> tuple[np.ndarray, np.ndarray, float]:
        """Unit-step response of G_a (Eq. 35) with the gain: ``(t, alpha_d, final value)``."""
        from .lmi import two_mass_relative
        from .response import model_step

        rm = two_mass_relative(self.plant(state.plant_key))
        A, B, C, D = rm.step_system(rm.relative_speed_gain(state.f), "differential", on_T=True)
        return model_step(A, B, C, D, t_end=1.5, n=600)

    def poles(self, state: TuningState) -> np.ndarray:
        from .tuning import elastic_poly

        return elastic_poly(self.plant(state.plant_key)).poles(state.f)

    def peak_attenuation_db(self, state: TuningState) -> float:
        """The resonance peak's attenuation (dB) by ``state.f``, as ``result.json`` has it."""
        from .kinds.analysis import peak_attenuation_db

        return peak_attenuation_db(self.plant(state.plant_key), state.f)

    # -- the start event ----------------------------------------------------------------------
    def _event_setup(self) -> Any:
        from .simulate import event_setup

        assert self._event_problem is not None
        spec = self._event_problem.spec.events["start"]
        return event_setup(spec, self._event_problem.vehicle)

    @staticmethod
    def event_key(key: tuple[float, float, float]) -> tuple[float, float]:
        """The part of the plant the event simulation sees: mass and stiffness factors (its
        damping comes from the vehicle's components, not from the two-mass c_b)."""
        return key[0], key[1]

    def _perturbation(self, key: tuple[float, float]) -> Any:
        from .simulate import PlantPerturbation

        mass, kb = key
        return PlantPerturbation(label="widget", k_b_scale=kb, mass_scale=mass)

    def _event_baseline(self, key: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        from .simulate import run_event
        from .strategies import Strategy

        run = run_event(self.event_setup(), Strategy("uncontrolled"), self._perturbation(key))
        return run.t_s, run.signals["a_x"]

    def _event_with_gain(self, key: tuple[float, float], f: float
                         ) -> tuple[np.ndarray, np.ndarray]:
        from .simulate import run_event
        from .strategies import Strategy

        strat = Strategy("compensation_feedback", compensation=True, feedback_gain=f)
        run = run_event(self.event_setup(), strat, self._perturbation(key))
        return run.t_s, run.signals["a_x"]

    @property
    def has_event(self) -> bool:
        return self._event_problem is not None

    # -- actions ------------------------------------------------------------------------------
    def tune(self, state: TuningState) -> float:
        """The smallest f that meets the requirements on the current plant (``min-gain``)."""
        from .tuning import Requirements, tune_gain

        res = tune_gain([("plant", self.plant(state.plant_key))],
                        Requirements(state.max_overshoot, state.max_settling_time_s))
        return res.f

    def export(self, state: TuningState, path: str | Path) -> Path:
        """Write ``gains.json`` for the current f and requirements (validated, atomic)."""
        from .gains import write_gains
        from .kinds.tuning import gains_for_gain

        return write_gains(path, gains_for_gain(self.vehicle, self.plant(state.plant_key),
                                                state.f, state.max_overshoot,
                                                state.max_settling_time_s))


class TuningPanel:
    """ipywidgets controls and a live figure over a :class:`TuningSession`.

    Display it with ``panel.widget`` (an ``ipywidgets.VBox``) in a notebook. Setting a
    control's ``value`` redraws at once; :meth:`figure_data` returns what is drawn, for tests.
    """

    def __init__(self, session: TuningSession, state: TuningState | None = None,
                 gains_path: str | Path = "gains.json") -> None:
        import ipywidgets as W
        from matplotlib.figure import Figure

        self.session = session
        self.state = state or TuningState()
        self.gains_path = Path(gains_path)
        self.redraw_times_s: list[float] = []
        s = self.state
        style = {"description_width": "150px"}
        lay = W.Layout(width="420px")
        self.controls = {
            "f": W.FloatSlider(value=s.f, min=0.0, max=600.0, step=1.0,
                               description="f (N m s/rad)", style=style, layout=lay),
            "max_overshoot": W.FloatSlider(value=s.max_overshoot, min=0.005, max=0.5,
                                           step=0.005, description="max overshoot",
                                           readout_format=".3f", style=style, layout=lay),
            "max_settling_time_s": W.FloatSlider(value=s.max_settling_time_s, min=0.05, max=2.0,
                                                 step=0.01, description="max settling (s)",
                                                 style=style, layout=lay),
            "mass_scale": W.FloatSlider(value=s.mass_scale, min=0.8, max=1.3, step=0.01,
                                        description="mass x", style=style, layout=lay),
            "k_b_scale": W.FloatSlider(value=s.k_b_scale, min=0.6, max=1.4, step=0.01,
                                       description="k_b x", style=style, layout=lay),
            "c_b_scale": W.FloatSlider(value=s.c_b_scale, min=0.5, max=2.0, step=0.01,
                                       description="c_b x", style=style, layout=lay),
        }
        self.tune_button = W.Button(description="tune (min gain)")
        self.export_button = W.Button(description="write gains.json")
        self.status = W.HTML()
        self.tune_button.on_click(lambda _b: self.tune())
        self.export_button.on_click(lambda _b: self.export())
        for name, c in self.controls.items():
            c.observe(self._on_change(name), names="value")
        self.fig = Figure(figsize=(10, 6.5), dpi=80, layout="constrained")
        self._build_axes()
        # The figure is shown as a PNG in an Image widget: no GUI backend is needed, it
        # works the same in Jupyter, in VS Code and when a notebook is executed headless.
        self.image = W.Image(format="png")
        self.widget = W.VBox([W.HBox([W.VBox(list(self.controls.values())),
                                      W.VBox([self.tune_button, self.export_button,
                                              self.status])]), self.image])
        self.redraw()

    # -- layout -------------------------------------------------------------------------------
    def _build_axes(self) -> None:
        ax = self.fig.subplots(2, 2)
        self.ax_locus, self.ax_bode, self.ax_step, self.ax_event = ax.ravel()
        a = self.ax_locus
        (self.l_locus_up,) = a.plot([], [], color="0.3", lw=1)
        (self.l_locus_dn,) = a.plot([], [], color="0.3", lw=1)
        (self.l_feasible,) = a.plot([], [], color="tab:green", lw=4, alpha=0.5,
                                    label="feasible f")
        (self.l_sector_up,) = a.plot([], [], color="tab:orange", ls="--", label="overshoot")
        (self.l_sector_dn,) = a.plot([], [], color="tab:orange", ls="--")
        (self.l_settle,) = a.plot([], [], color="tab:purple", ls="--", label="settling")
        (self.l_poles,) = a.plot([], [], "rx", ms=10, mew=2, label="poles at f")
        a.set_xlabel("Re s (1/s)")
        a.set_ylabel("Im s (rad/s)")
        a.set_title("root locus of the elastic mode against f", fontsize=10)
        a.legend(loc="lower left", fontsize=8)
        a.grid(alpha=0.3)
        b = self.ax_bode
        (self.l_open,) = b.semilogx(_FREQ_HZ, np.ones_like(_FREQ_HZ), color="k", label="open")
        (self.l_closed,) = b.semilogx(_FREQ_HZ, np.ones_like(_FREQ_HZ), color="tab:red",
                                      label="closed")
        b.set_xlabel("frequency (Hz)")
        b.set_ylabel("|G| (dB)")
        b.set_title("Bode of G(s) = w_d / T")
        b.legend(fontsize=8)
        b.grid(True, which="both", alpha=0.3)
        c = self.ax_step
        (self.l_step,) = c.plot([], [], color="tab:blue")
        (self.l_over,) = c.plot([], [], color="tab:orange", ls="--", label="overshoot bound")
        (self.l_band_hi,) = c.plot([], [], color="tab:purple", ls=":", label="2 % band")
        (self.l_band_lo,) = c.plot([], [], color="tab:purple", ls=":")
        (self.l_ts,) = c.plot([], [], color="tab:purple", ls="--", label="settling time")
        c.set_xlabel("t (s)")
        c.set_ylabel("alpha_d per N m (rad/s^2)")
        c.set_title("step response of G_a (Eq. 35)")
        c.legend(fontsize=8)
        c.grid(alpha=0.3)
        e = self.ax_event
        (self.l_ev0,) = e.plot([], [], color="0.5", lw=0.8, label="uncontrolled")
        (self.l_ev1,) = e.plot([], [], color="tab:red", lw=1, label="compensation + feedback f")
        e.set_xlabel("t (s)")
        e.set_ylabel("a_x (m/s^2)")
        e.set_title("engine start: body acceleration")
        e.legend(fontsize=8, loc="lower left")
        e.grid(alpha=0.3)
        self.t_locus = a.text(0.02, 0.94, "", transform=a.transAxes, fontsize=9)
        self.t_bode = b.text(0.02, 0.04, "", transform=b.transAxes, fontsize=9)
        self.t_event = e.text(0.02, 0.92, "", transform=e.transAxes, fontsize=9)
        self._dynamic = (self.l_locus_up, self.l_locus_dn, self.l_feasible, self.l_sector_up,
                         self.l_sector_dn, self.l_settle, self.l_poles, self.t_locus,
                         self.l_open, self.l_closed, self.t_bode, self.l_step, self.l_over,
                         self.l_band_hi, self.l_band_lo, self.l_ts, self.l_ev0, self.l_ev1,
                         self.t_event)

    # -- interaction --------------------------------------------------------------------------
    def _on_change(self, name: str) -> Any:
        def cb(change: dict[str, Any]) -> None:
            self.state = replace(self.state, **{name: float(change["new"])})
            self.redraw()
        return cb

    def set(self, **values: float) -> None:
        """Set controls by name (as a user would), redrawing once per control."""
        for k, v in values.items():
            self.controls[k].value = v

    def tune(self) -> float | None:
        """Run the gain tuning on the current plant and move the f slider to its answer."""
        try:
            f = self.session.tune(self.state)
        except NoSolutionError as exc:
            self.status.value = f"<b>no gain:</b> {exc}"
            return None
        self.controls["f"].value = round(f, 6)
        self.status.value = f"tuned: f = {f:.3f} N m s/rad"
        return f

    def export(self) -> Path:
        p = self.session.export(self.state, self.gains_path)
        self.status.value = f"wrote {p}"
        return p

    def redraw(self) -> None:
        """Update every data-bearing artist for :attr:`state` and re-encode the figure.

        The axes, ticks, labels and legends are drawn once with limits that cover the
        controls' ranges and kept as a bitmap; a redraw restores it and draws only the data
        (blitting), so no control triggers a new layout.
        """
        t0 = time.perf_counter()
        if getattr(self, "_background", None) is None:
            self._draw_background()
        self._draw_data(self.state)
        self.redraw_times_s.append(time.perf_counter() - t0)

    def _draw_background(self) -> None:

        ses = self.session
        c = self.controls
        key = self.state.plant_key
        wn_hi = abs(ses.locus((c["mass_scale"].min, c["k_b_scale"].max, 1.0))[1][0, 0])
        sig_hi = 4.0 / c["max_settling_time_s"].min
        self.ax_locus.set_xlim(-1.25 * max(sig_hi, 2 * wn_hi), 0.1 * wn_hi)
        self.ax_locus.set_ylim(-1.3 * wn_hi, 1.3 * wn_hi)
        ops = [20 * np.log10(ses.open_bode((m, k, 1.0)))
               for m in (c["mass_scale"].min, c["mass_scale"].max)
               for k in (c["k_b_scale"].min, c["k_b_scale"].max)]
        self.ax_bode.set_ylim(min(o.min() for o in ops) - 12, max(o.max() for o in ops) + 3)
        lo, hi = 0.0, 0.0
        for m in (c["mass_scale"].min, c["mass_scale"].max):
            t, y, yf = ses.step(replace(self.state, f=0.0, mass_scale=m))
            lo, hi = min(lo, float(np.min(y / yf))), max(hi, float(np.max(y / yf)))
        pad = 0.05 * (hi - lo)
        self.ax_step.set_xlim(0, t[-1])
        self.ax_step.set_ylim(lo - pad, hi + pad)
        self.ax_step.set_ylabel("alpha_d / final value (-)")
        if ses.has_event:
            t0e, a0 = ses.event_baseline(ses.event_key(key))
            self.ax_event.set_xlim(t0e[0], t0e[-1])
            lim = 1.4 * max(float(np.max(np.abs(a0))), 1e-3)
            self.ax_event.set_ylim(-lim, lim)
        self._canvas, self._background = blit_background(self.fig, self._dynamic)

    def _draw_data(self, s: TuningState) -> None:
        from .requirements import overshoot_to_damping

        ses, key = self.session, s.plant_key
        fs, locus = ses.locus(key)
        self.l_locus_up.set_data(locus[:, 0].real, locus[:, 0].imag)
        self.l_locus_dn.set_data(locus[:, 1].real, locus[:, 1].imag)
        poles = ses.poles(s)
        self.l_poles.set_data(poles.real, poles.imag)
        xlo = self.ax_locus.get_xlim()[0]
        r = float(np.hypot(xlo, self.ax_locus.get_ylim()[1]))
        ang = math.acos(min(overshoot_to_damping(s.max_overshoot), 1.0))
        self.l_sector_up.set_data([0, -r * math.cos(ang)], [0, r * math.sin(ang)])
        self.l_sector_dn.set_data([0, -r * math.cos(ang)], [0, -r * math.sin(ang)])
        sig = 4.0 / s.max_settling_time_s
        self.l_settle.set_data([-sig, -sig], [-r, r])
        iv = ses.interval(key, s.max_overshoot, s.max_settling_time_s)
        if isinstance(iv, tuple):
            mask = (fs >= iv[0]) & (fs <= iv[1])
            self.l_feasible.set_data(locus[mask, 0].real, locus[mask, 0].imag)
            self.t_locus.set_text(f"feasible f: [{iv[0]:.1f}, {iv[1]:.1f}] N m s/rad")
        else:
            self.l_feasible.set_data([], [])
            self.t_locus.set_text("no feasible f: " + iv.split(":")[0][:70])
        self.l_open.set_ydata(20 * np.log10(ses.open_bode(key)))
        self.l_closed.set_ydata(20 * np.log10(ses.closed_bode(s)))
        self.t_bode.set_text(f"f = {s.f:.1f}: attenuation {ses.peak_attenuation_db(s):.1f} dB")
        t, y, yf = ses.step(s)
        self.l_step.set_data(t, y / yf)
        self.l_over.set_data([0, t[-1]], [1 + s.max_overshoot] * 2)
        self.l_band_hi.set_data([0, t[-1]], [1.02] * 2)
        self.l_band_lo.set_data([0, t[-1]], [0.98] * 2)
        self.l_ts.set_data([s.max_settling_time_s] * 2, list(self.ax_step.get_ylim()))
        if ses.has_event:
            ek = ses.event_key(key)
            t0e, a0 = ses.event_baseline(ek)
            t1e, a1 = ses.event_with_gain(ek, round(s.f, 6))
            self.l_ev0.set_data(t0e, a0)
            self.l_ev1.set_data(t1e, a1)
            self.t_event.set_text(f"peak |a_x| {np.max(np.abs(a1[t1e >= 0])):.2f} m/s^2 "
                                  f"(uncontrolled {np.max(np.abs(a0[t0e >= 0])):.2f})")
        self.image.value = blit_png(self._canvas, self._background, self._dynamic)

    def figure_data(self) -> dict[str, Any]:
        """What is drawn: the lines' data, by name (for tests and scripting)."""
        names = ["l_poles", "l_closed", "l_open", "l_step", "l_feasible", "l_sector_up",
                 "l_settle", "l_ev0", "l_ev1"]
        return {n[2:]: tuple(np.asarray(a, dtype=float).copy()
                             for a in getattr(self, n).get_data()) for n in names}


class OcpPanel:
    """Limits and weights of a torque-OCP problem as controls; solve with a progress display.

    Parameters
    ----------
    problem_file
        A ``kind = "torque-ocp"`` problem (``crank-ocp.toml`` or ``stop-ocp.toml``).

    :meth:`solve` solves the problem as the controls set it, printing the solver's progress
    into :attr:`progress`, then shows all strategies overlaid, the torques and powers against
    their limits and, when the sweep is on, the Pareto front of peak |a_x| against cranking
    time. :attr:`result` is the :class:`hevopt.kinds.ocp.OCPResult`.
    """

    def __init__(self, problem_file: str | Path) -> None:
        import ipywidgets as W

        self.problem = load_problem(problem_file)
        if self.problem.kind != "torque-ocp":
            from .errors import ProblemError

            raise ProblemError(problem_file, "kind", self.problem.kind,
                               "a torque-ocp problem is expected")
        spec = self.problem.spec
        ocp = spec.ocp
        lim, w = ocp.limits, ocp.weights
        battery = (lim.battery_power_w if lim.battery_power_w is not None
                   else self.problem.vehicle.battery.power_limit_w)
        style = {"description_width": "170px"}
        lay = W.Layout(width="460px")
        lo, hi = ocp.crank_time_s
        self.controls = {
            "battery_power_kw": W.FloatSlider(value=battery / 1e3, min=2.0, max=60.0, step=0.5,
                                              description="battery limit (kW)", style=style,
                                              layout=lay),
            "wheel_torque_band_nm": W.FloatSlider(value=lim.wheel_torque_band_nm, min=10.0,
                                                  max=400.0, step=5.0,
                                                  description="wheel torque band (N m)",
                                                  style=style, layout=lay),
            "crank_time_s": W.FloatRangeSlider(value=(lo, hi), min=0.2, max=1.5, step=0.01,
                                               description=("cranking time (s)"
                                                            if ocp.event == "start"
                                                            else "run-down time (s)"),
                                               style=style, layout=lay),
            "accel": W.FloatLogSlider(value=w.accel, base=10, min=-3, max=2,
                                      description="weight: accel", style=style, layout=lay),
            "jerk": W.FloatLogSlider(value=w.jerk, base=10, min=-6, max=0,
                                     description="weight: jerk", style=style, layout=lay),
            "torque_rate": W.FloatLogSlider(value=w.torque_rate, base=10, min=-6, max=0,
                                            description="weight: torque rate", style=style,
                                            layout=lay),
            "energy": W.FloatLogSlider(value=w.energy, base=10, min=-7, max=0,
                                       description="weight: energy", style=style, layout=lay),
            "robustness": W.Checkbox(value=False, description="perturbed plants too"),
            "pareto": W.Checkbox(value=bool(spec.pareto_crank_times_s),
                                 description="Pareto sweep over cranking time"),
        }
        self.solve_button = W.Button(description="solve")
        self.solve_button.on_click(lambda _b: self.solve())
        self.progress = W.Output(layout=W.Layout(max_height="220px", overflow="auto"))
        self.status = W.HTML()
        self.images = {k: W.Image(format="png") for k in ("strategies", "limits", "torques",
                                                           "pareto")}
        self.result: Any = None
        self.widget = W.VBox([W.VBox(list(self.controls.values())),
                              W.HBox([self.solve_button, self.status]), self.progress,
                              W.HBox([self.images["strategies"], self.images["limits"]]),
                              W.HBox([self.images["torques"], self.images["pareto"]])])

    def set(self, **values: Any) -> None:
        """Set controls by name, as a user would."""
        for k, v in values.items():
            self.controls[k].value = v

    def problem_for_controls(self) -> Problem:
        """The problem as the controls set it."""
        from .ocp import OCPWeights

        c = {k: w.value for k, w in self.controls.items()}
        spec = self.problem.spec
        lo, hi = c["crank_time_s"]
        ocp = replace(spec.ocp, crank_time_s=(float(lo), float(hi)),
                      weights=OCPWeights(accel=c["accel"], jerk=c["jerk"],
                                         torque_rate=c["torque_rate"], energy=c["energy"]),
                      limits=replace(spec.ocp.limits,
                                     battery_power_w=1e3 * float(c["battery_power_kw"]),
                                     wheel_torque_band_nm=float(c["wheel_torque_band_nm"])))
        spec = replace(spec, ocp=ocp,
                       perturbations=spec.perturbations if c["robustness"] else (),
                       pareto_crank_times_s=(spec.pareto_crank_times_s if c["pareto"] else ()))
        return replace(self.problem, spec=spec)

    def solve(self) -> Any:
        """Solve with the controls' settings; returns the result (``None`` if there is none)."""
        from .kinds.ocp import solve

        self.progress.clear_output()
        self.status.value = "solving..."
        t0 = time.perf_counter()
        with self.progress:
            try:
                self.result = solve(self.problem_for_controls(), progress=True)
            except NoSolutionError as exc:
                self.result = None
                self.status.value = f"<b>no solution:</b> {exc}"
                return None
        r = self.result
        self.status.value = (f"{r.solution.status}: objective {r.solution.objective:.4g}, "
                             f"{r.solution.iterations} iterations, cranking time "
                             f"{r.solution.crank_time_s:.3f} s ({time.perf_counter() - t0:.1f} s)")
        self._show()
        return r

    def _show(self) -> None:
        from .plots.ocp import limits_figure, pareto_figure, strategies_figure, torques_figure

        r = self.result
        figs = {"strategies": strategies_figure(r), "limits": limits_figure(r),
                "torques": torques_figure(r)}
        if r.pareto:
            figs["pareto"] = pareto_figure(r)
        for k, img in self.images.items():
            if k in figs:
                buf = io.BytesIO()
                figs[k].savefig(buf, format="png", dpi=70)
                img.value = buf.getvalue()
            else:
                img.value = b""

    def peaks(self) -> dict[str, float]:
        """Peak |a_x| (m/s^2) by strategy on the nominal plant, from the last solve."""
        if self.result is None:
            return {}
        return {n: run.metrics.peak_abs_accel for n, run in self.result.runs.items()}


def blit_background(fig: Any, dynamic: Sequence[Any]) -> tuple[Any, Any]:
    """Draw ``fig`` once without its ``dynamic`` artists and keep that picture: the canvas and
    the background a redraw restores before it draws only the artists that changed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    for a in dynamic:
        a.set_animated(True)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    fig.set_layout_engine("none")  # keep this layout: no re-layout on redraws
    return canvas, canvas.copy_from_bbox(fig.bbox)


def blit_png(canvas: Any, background: Any, dynamic: Sequence[Any], *,
             palette: bool = False) -> bytes:
    """The background with the ``dynamic`` artists drawn on it, as PNG bytes (``palette``: a
    256-colour palette image, a third of the encoding time of full colour at half the size,
    for figures of a few dozen colours)."""
    from PIL import Image

    canvas.restore_region(background)
    for a in dynamic:
        a.axes.draw_artist(a)
    w, h = canvas.get_width_height()
    img = Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
    if palette:
        img = img.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE)
    buf = io.BytesIO()
    img.save(buf, format="png", compress_level=1)
    return buf.getvalue()

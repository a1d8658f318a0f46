"""The estimator panel of the interactive notebook: sensor noise and Kalman tuning, live.

Two layers, as in :mod:`hevopt.widgets`:

* :class:`EstimatorSession` computes what the panel shows for an :class:`EstimatorState`
  (sensor noise levels, the resolvers' tracking bandwidth, the Kalman filter's process noises,
  the feedback gain f), caching each piece by what it depends on: the Kalman design
  (:func:`hevopt.estimation.chain.chain_estimator`) by the sensors and the process noises, the
  sensors' readings of the simulated start by the sensors alone, the loop on exact states by
  f alone. The plant's run of the start is simulated once.
* :class:`EstimatorPanel` lays ipywidgets controls beside one blitted matplotlib figure: the
  error dynamics' eigenvalues as frequency and damping (with the chain's elastic modes and
  the tracking bandwidth), the Nyquist plot and the sensitivity of the paper's feedback f
  closed through the estimator against the same gain on exact states
  (:mod:`hevopt.estimation.loops`), and the relative speed ``w_d - w_b`` estimated against the
  truth on the simulated start.

The margins (gain, phase, delay margin, sensitivity peak) are loops.py's numbers, which take a
few seconds: they are computed on the **margins** button and kept, so returning to a setting
shows them at once. The estimate on the start is re-run on each change unless its checkbox is
off (it is the costliest live piece). Redraw times: ``benchmarks/bench_widgets.py``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .problem import Problem, load_problem

__all__ = ["EstimatorPanel", "EstimatorSession", "EstimatorState"]

_LOOP_HZ = np.geomspace(0.3, 499.0, 120)
"""Frequencies of the loops' Nyquist and sensitivity curves (Hz, up to Nyquist at 1 kHz)."""

_EIG_HZ = (0.5, 500.0)
"""Frequency range of the eigenvalue view (Hz): slower poles are drawn at its left edge."""


@dataclass(frozen=True)
class EstimatorState:
    """What the estimator panel's controls set.

    Attributes
    ----------
    f
        The transfer-path feedback gain closed through the estimator (N m s/rad).
    resolver_noise_rad
        White angle noise of both resolvers, rms (rad).
    resolver_bits
        Both resolvers' resolution (counts a revolution ``2^bits``).
    tracking_bandwidth_hz
        Both resolvers' speed tracking-loop bandwidth (Hz).
    edge_timer_s
        Time-stamp resolution of the crank and ABS edges (s): the Kalman design sees it in the
        wheel speed's noise; the crank's angle noise is one tooth pitch, whatever the timer.
    wheel_teeth
        Teeth of the ABS tone wheel (the wheel speed's quantisation: one pitch over the time
        between edges).
    engine_torque_nm, motor_torque_nm, shaft_speed_rad_s
        The Kalman filter's process noises per sample
        (:class:`hevopt.estimation.chain.EstimatorNoise`).
    """

    f: float = 150.0
    resolver_noise_rad: float = 2e-4
    resolver_bits: int = 12
    tracking_bandwidth_hz: float = 200.0
    edge_timer_s: float = 1e-6
    wheel_teeth: int = 48
    engine_torque_nm: float = 2.0
    motor_torque_nm: float = 0.5
    shaft_speed_rad_s: float = 2e-3

    @classmethod
    def of(cls, sensors: Any, noise: Any, f: float = 150.0) -> EstimatorState:
        """The state of a sensor set and an :class:`EstimatorNoise` (MG1's resolver and the
        wheel's timer stand for both resolvers and both timers)."""
        return cls(f=f, resolver_noise_rad=sensors.mg1.noise_rad,
                   resolver_bits=sensors.mg1.bits,
                   tracking_bandwidth_hz=sensors.mg1.tracking_bandwidth_hz,
                   edge_timer_s=sensors.wheel.timer_resolution_s,
                   wheel_teeth=sensors.wheel.teeth, engine_torque_nm=noise.engine_torque_nm,
                   motor_torque_nm=noise.motor_torque_nm,
                   shaft_speed_rad_s=noise.shaft_speed_rad_s)

    def sensors(self, base: Any) -> Any:
        """``base`` (a :class:`hevopt.sensors.SensorSet`) with this state's settings."""
        res = {"noise_rad": self.resolver_noise_rad, "bits": int(self.resolver_bits),
               "tracking_bandwidth_hz": self.tracking_bandwidth_hz}
        return replace(base, mg1=replace(base.mg1, **res), mg2=replace(base.mg2, **res),
                       crank=replace(base.crank, timer_resolution_s=self.edge_timer_s),
                       wheel=replace(base.wheel, teeth=int(self.wheel_teeth),
                                     timer_resolution_s=self.edge_timer_s))

    def noise(self) -> Any:
        from .estimation.chain import EstimatorNoise

        return EstimatorNoise(engine_torque_nm=self.engine_torque_nm,
                              motor_torque_nm=self.motor_torque_nm,
                              shaft_speed_rad_s=self.shaft_speed_rad_s)


def mean_rate(eigenvalues: np.ndarray, sample_time_s: float) -> float:
    """The error dynamics' mean decay rate ``-mean(ln|z|) / Ts`` (1/s): ``|det|`` of the error
    dynamics is ``det R / det(C P C^T + R)`` times ``|det Phi|``, so a larger process noise
    (a larger ``P``) makes it faster, whatever each eigenvalue does."""
    return float(-np.mean(np.log(np.abs(eigenvalues))) / sample_time_s)


class EstimatorSession:
    """The computations behind the estimator panel, cached by what each depends on.

    Parameters
    ----------
    problem_file
        A ``kind = "observer-design"`` problem: its vehicle, sensors, sample time and Kalman
        tuning are the panel's start; its ``[verification]`` event (with the plant's ripple
        scaled as there) is the simulated start the estimate is drawn on.

    Raises
    ------
    ProblemError
        When the file is not an observer-design problem (or is invalid).
    """

    def __init__(self, problem_file: str | Path) -> None:
        self.problem: Problem = load_problem(problem_file)
        if self.problem.kind != "observer-design":
            from .errors import ProblemError

            raise ProblemError(problem_file, "kind", self.problem.kind,
                               "an observer-design problem is expected")
        spec = self.problem.spec
        self.vehicle = self.problem.vehicle
        self.base_sensors = spec.sensors
        self.sample_time_s = float(spec.sample_time_s)
        self.initial = EstimatorState.of(spec.sensors, spec.noise)
        self._verification = spec.verification
        # per-instance caches (functools caches on methods would hold self forever)
        self.design = lru_cache(maxsize=64)(self._design)
        self.loop_response = lru_cache(maxsize=64)(self._loop_response)
        self.exact_response = lru_cache(maxsize=64)(self._exact_response)
        self._margins_done: dict[tuple[Any, Any, float], tuple[Any, Any] | str] = {}
        self.plant_run = lru_cache(maxsize=1)(self._plant_run)
        self.readings = lru_cache(maxsize=32)(self._readings)
        self._engine_model: dict[Any, np.ndarray] = {}
        self.w_rel_estimate = lru_cache(maxsize=64)(self._w_rel_estimate)

    @property
    def has_trace(self) -> bool:
        return self._verification is not None

    # -- the design ---------------------------------------------------------------------------
    def _design(self, sensors: Any, noise: Any) -> Any:
        """The Kalman design, or the reason there is none (a string)."""
        from .estimation.chain import chain_estimator

        try:
            return chain_estimator(self.vehicle, sensors, self.sample_time_s, noise)
        except (ValueError, np.linalg.LinAlgError) as exc:
            return f"no stable estimator: {exc}"

    def design_for(self, s: EstimatorState) -> Any:
        return self.design(s.sensors(self.base_sensors), s.noise())

    def chain_modes_hz(self) -> np.ndarray:
        """Natural frequencies (Hz) of the chain's oscillating modes (the estimator's model,
        open loop): what its poles should be faster than."""
        from .estimation.chain import estimator_continuous_model

        lam = np.linalg.eigvals(estimator_continuous_model(self.vehicle)[0])
        osc = lam[lam.imag > 1e-6]
        return np.sort(np.abs(osc) / (2 * math.pi))

    # -- the loops ----------------------------------------------------------------------------
    def _gain(self, f: float) -> np.ndarray:
        from .estimation.loops import relative_speed_gain

        return relative_speed_gain(self.vehicle, f)

    def _exact_gain(self, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, K_rel)`` of the same feedback on the chain's exact relative states (as
        the observer-design kind forms it)."""
        from .lmi import chain_relative
        from .models.gearset import ring_torque_split

        v = self.vehicle
        rel = chain_relative(v, "motors")
        s1, s2 = (float(x) for x in ring_torque_split()(v.gear_set.i01, v.gear_set.i02))
        return rel.A, rel.B, np.vstack([s1, s2]) * (-f / v.gear_set.eta) @ rel.C_rel

    def _loop_response(self, sensors: Any, noise: Any, f: float) -> np.ndarray | None:
        """``L(exp(j w Ts))`` at :data:`_LOOP_HZ` of the loop through the estimator broken at
        each motor (``(2, n)``), or ``None`` without a design."""
        from .estimation.loops import observer_loops
        from .margins import loop_frequency_response

        est = self.design(sensors, noise)
        if isinstance(est, str):
            return None
        return np.array([loop_frequency_response(L, _LOOP_HZ)
                         for L in observer_loops(self.vehicle, est, self._gain(f))])

    def _exact_response(self, f: float) -> np.ndarray:
        from .margins import input_loops, loop_frequency_response

        A, B, K = self._exact_gain(f)
        return np.array([loop_frequency_response(L, _LOOP_HZ)
                         for L in input_loops(A, B, K, self.sample_time_s, 1)])

    def _margins_key(self, s: EstimatorState) -> tuple[Any, Any, float]:
        return s.sensors(self.base_sensors), s.noise(), round(s.f, 6)

    def margins_for(self, s: EstimatorState, compute: bool = True
                    ) -> tuple[Any, Any] | str | None:
        """loops.py's margins of f through the estimator and of f on exact states
        (:class:`hevopt.margins.InputLoopMargins` each; a few seconds, kept), or the reason
        there is no estimator; ``None`` when not computed yet and ``compute`` is false."""
        from .estimation.loops import observer_loop_margins, state_loop_margins

        key = self._margins_key(s)
        if key not in self._margins_done:
            if not compute:
                return None
            sensors, noise, f = key
            est = self.design(sensors, noise)
            if isinstance(est, str):
                self._margins_done[key] = est
            else:
                K = self._exact_gain(f)[2]
                self._margins_done[key] = (
                    observer_loop_margins(self.vehicle, est, self._gain(f)),
                    state_loop_margins(self.vehicle, K, self.sample_time_s))
        return self._margins_done[key]

    # -- the simulated start ------------------------------------------------------------------
    def _plant_run(self) -> tuple[Any, dict[str, np.ndarray]]:
        """The event setup and :func:`hevopt.estimation.verify.estimator_traces` at the
        problem's own sensors and design (its plant signals do not depend on the sensors:
        the estimators only watch)."""
        from .estimation.ripple import ripple_estimator
        from .estimation.verify import estimator_traces
        from .simulate import EventSpec, PlantPerturbation, event_setup
        from .strategies import Strategy

        ver = self._verification
        assert ver is not None
        spec = self.problem.spec
        setup = event_setup(EventSpec(ver["event"], control_period_s=self.sample_time_s),
                            self.vehicle)
        pert = PlantPerturbation(f"ripple{(ver['ripple_scale'] - 1) * 100:+.0f}%",
                                 ripple_scale=ver["ripple_scale"])
        est = self.design(self.base_sensors, spec.noise)
        if isinstance(est, str):
            from .errors import NoSolutionError

            raise NoSolutionError(f"{self.problem.file.name}: {est}")
        rip = ripple_estimator(self.vehicle.engine.cylinders, self.sample_time_s,
                               harmonics=spec.harmonics,
                               coefficient_std_nm=spec.coefficient_std_nm,
                               observation_std_nm=spec.observation_std_nm)
        return setup, estimator_traces(setup, self.base_sensors, est, rip,
                                       Strategy("compensation", compensation=True), pert)

    def w_rel_true(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, w_d - w_b)`` of the simulated start (s, rad/s)."""
        _, tr = self.plant_run()
        return tr["t_s"], tr["sig_w_d"] - tr["sig_w_b"]

    def _readings(self, sensors: Any) -> tuple[np.ndarray, np.ndarray]:
        """The estimator's inputs ``u`` and measurements ``y`` on the simulated start for a
        sensor set: the steps of :func:`~hevopt.estimation.verify.estimator_traces` after its
        simulation (the controller's engine torque follows the measured crank angle)."""
        from .estimation.chain import ACCEL_MEASUREMENT, ESTIMATOR_MEASUREMENTS
        from .models.engine import engine_torque_numeric
        from .sensors import measure

        setup, tr = self.plant_run()
        g = self.vehicle.gear_set
        X = tr["X"]
        sig = {k[4:]: val for k, val in tr.items() if k.startswith("sig_")}
        m = measure(sensors, setup.t_s, sig, i01=g.i01, i02=g.i02,
                    theta_pc0=float(X[0, 0] - X[1, 0]),
                    engine_running=setup.spec.event == "stop")
        # the crank's readings depend on the tooth wheel alone (no random noise): so does
        # the controller's engine torque at them, kept apart from the resolvers' settings
        T_model = self._engine_model.get(sensors.crank)
        if T_model is None:
            if len(self._engine_model) >= 32:
                self._engine_model.clear()
            T_model = engine_torque_numeric(self.vehicle.engine, m["theta_e"], m["w_e"],
                                            setup.fired)["T"]
            self._engine_model[sensors.crank] = T_model
        n = setup.t_s.size
        u = np.vstack([sig["T1_applied"], sig["T2_applied"], T_model,
                       np.full(n, setup.T_road_nm)])
        # the accelerometer's reading last, as the estimator takes it when it has one
        names = [*ESTIMATOR_MEASUREMENTS, *([ACCEL_MEASUREMENT] if ACCEL_MEASUREMENT in m else [])]
        return u, np.vstack([m[k] for k in names])

    def _w_rel_estimate(self, sensors: Any, noise: Any) -> np.ndarray | None:
        """The estimated ``w_d - w_b`` (rad/s) on the simulated start, or ``None``."""
        from .estimation.chain import run_chain_estimator
        from .plant import PLANT_STATES

        est = self.design(sensors, noise)
        if isinstance(est, str):
            return None
        setup, _ = self.plant_run()
        u, y = self.readings(sensors)
        y = y[:len(est.measurements)]  # an accelerometer the estimator leaves out
        eta = self.vehicle.gear_set.eta
        row = np.zeros(est.Phi.shape[0])
        row[PLANT_STATES.index("w_r")] = 1.0 / eta
        row[PLANT_STATES.index("w_b")] = -1.0
        x0 = np.zeros(est.Phi.shape[0])  # d_eng and the accelerometer's states start at 0
        x0[:setup.x0.size] = setup.x0
        out = modal_output(est, x0, u, y, row)
        if out is None:  # error dynamics not safely diagonalisable: the plain recursion
            out = row @ run_chain_estimator(est, x0, u, y)
        return out

    def w_rel_for(self, s: EstimatorState) -> np.ndarray | None:
        return self.w_rel_estimate(s.sensors(self.base_sensors), s.noise())


def modal_output(est: Any, x0: np.ndarray, u: np.ndarray, y: np.ndarray, row: np.ndarray
                 ) -> np.ndarray | None:
    """``row @ x_hat`` of :func:`hevopt.estimation.chain.run_chain_estimator`'s recursion,
    run in the error dynamics' modal coordinates by :func:`scipy.signal.lfilter` (one
    first-order filter a mode; the plain recursion is a Python loop over the samples, 30 ms
    of a redraw). ``None`` when the eigenvectors are too ill-conditioned to trust."""
    from scipy.signal import lfilter

    n = est.Phi.shape[0]
    IMC = np.eye(n) - est.M @ est.C
    lam, V = np.linalg.eig(IMC @ est.Phi)
    if np.linalg.cond(V) > 1e6:
        return None
    Vi = np.linalg.inv(V)
    # x_k = (I - M C) (Phi x_{k-1} + Gamma u_{k-1}) + M y_k, the first sample corrected only
    b = Vi @ (IMC @ est.Gamma @ u[:, :-1] + est.M @ y[:, 1:])
    q0 = Vi @ (x0 + est.M @ (y[:, 0] - est.C @ x0))
    q = np.empty((n, y.shape[1]), dtype=complex)
    q[:, 0] = q0
    for i in range(n):
        q[i, 1:] = lfilter([1.0], [1.0, -lam[i]], b[i], zi=[lam[i] * q0[i]])[0]
    return ((row @ V) @ q).real


def _eig_view(eig: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequency (Hz, clipped to :data:`_EIG_HZ`) and damping ratio of z-plane poles,
    through ``s = ln(z) / Ts``."""
    s = np.log(eig.astype(complex)) / Ts
    wn = np.abs(s)
    return np.clip(wn / (2 * math.pi), *_EIG_HZ), -s.real / np.maximum(wn, 1e-300)


class EstimatorPanel:
    """ipywidgets controls and a live figure over an :class:`EstimatorSession`.

    Display it with ``panel.widget``. Setting a control's ``value`` redraws at once;
    :meth:`figure_data` returns what is drawn, :attr:`redraw_times_s` how long each redraw
    took (target < 150 ms), :meth:`compute_margins` is the **margins** button.
    """

    def __init__(self, session: EstimatorSession, state: EstimatorState | None = None) -> None:
        import ipywidgets as W
        from matplotlib.figure import Figure

        self.session = session
        self.state = state or session.initial
        self.redraw_times_s: list[float] = []
        s = self.state
        style = {"description_width": "170px"}
        lay = W.Layout(width="440px")

        def log_slider(value: float, lo: float, hi: float, desc: str) -> Any:
            return W.FloatLogSlider(value=value, base=10, min=lo, max=hi, step=0.05,
                                    description=desc, readout_format=".2e", style=style,
                                    layout=lay)

        self.controls: dict[str, Any] = {
            "f": W.FloatSlider(value=s.f, min=0.0, max=600.0, step=1.0,
                               description="f (N m s/rad)", style=style, layout=lay),
            "resolver_noise_rad": log_slider(s.resolver_noise_rad, -5, -2,
                                             "resolver noise (rad rms)"),
            "resolver_bits": W.IntSlider(value=s.resolver_bits, min=8, max=16,
                                         description="resolver bits", style=style, layout=lay),
            "tracking_bandwidth_hz": W.FloatSlider(value=s.tracking_bandwidth_hz, min=20.0,
                                                   max=480.0, step=5.0,
                                                   description="tracking bandwidth (Hz)",
                                                   style=style, layout=lay),
            "edge_timer_s": log_slider(s.edge_timer_s, -7, -4, "edge timer resolution (s)"),
            "wheel_teeth": W.IntSlider(value=s.wheel_teeth, min=24, max=100,
                                       description="ABS wheel teeth", style=style, layout=lay),
            "engine_torque_nm": log_slider(s.engine_torque_nm, -1, 1.5,
                                           "Q: engine torque (N m)"),
            "motor_torque_nm": log_slider(s.motor_torque_nm, -2, 1, "Q: motor torque (N m)"),
            "shaft_speed_rad_s": log_slider(s.shaft_speed_rad_s, -4, -1,
                                            "Q: shaft speed (rad/s)"),
        }
        self.margins_button = W.Button(description="margins (a few s)")
        self.margins_button.on_click(lambda _b: self.compute_margins())
        self.reset_button = W.Button(description="reset to the problem's")
        self.reset_button.on_click(lambda _b: self.set_state(self.session.initial))
        self._hold = False
        # the start's estimate is the costliest live piece (the sensors and the filter re-run
        # over the event, about half a sensor slider's redraw): it can be left out while
        # tuning the design, and ticked back on
        self.live_trace = W.Checkbox(value=session.has_trace, disabled=not session.has_trace,
                                     description="estimate on the start")
        self.live_trace.observe(lambda _c: self.redraw(), names="value")
        self.status = W.HTML()
        self.margins_html = W.HTML()
        self.readout = W.HTML()
        for name, c in self.controls.items():
            c.observe(self._on_change(name), names="value")
        self.fig = Figure(figsize=(10, 6.5), dpi=72, layout="constrained")
        self._build_axes()
        self.image = W.Image(format="png")
        self.widget = W.VBox([W.HBox([W.VBox(list(self.controls.values())),
                                      W.VBox([self.readout, self.live_trace,
                                              W.HBox([self.margins_button,
                                                      self.reset_button]),
                                              self.margins_html, self.status])]),
                              self.image])
        self.redraw()

    # -- layout -------------------------------------------------------------------------------
    def _build_axes(self) -> None:
        ax = self.fig.subplots(2, 2)
        self.ax_eig, self.ax_nyq, self.ax_sens, self.ax_trace = ax.ravel()
        a = self.ax_eig
        for fm in self.session.chain_modes_hz():
            if _EIG_HZ[0] < fm < _EIG_HZ[1]:
                a.axvline(fm, color="0.6", lw=0.8, ls=":")
        a.plot([], [], color="0.6", lw=0.8, ls=":", label="chain modes")
        (self.l_track,) = a.plot([], [], color="tab:green", ls="--",
                                 label="tracking bandwidth")
        (self.l_eig,) = a.semilogx([], [], "rx", ms=8, mew=2, label="error dynamics")
        a.set_xlim(*_EIG_HZ)
        a.set_ylim(-0.05, 1.1)
        a.set_xlabel("natural frequency (Hz)")
        a.set_ylabel("damping ratio (-)")
        a.set_title("estimator eigenvalues, s = ln(z)/Ts", fontsize=10)
        a.legend(fontsize=8, loc="lower right")
        a.grid(True, which="both", alpha=0.3)
        b = self.ax_nyq
        th = np.linspace(0, 2 * math.pi, 200)
        b.plot(-1 + np.cos(th) * 0.5, np.sin(th) * 0.5, color="0.8", lw=0.8)
        b.plot([-1], [0], "k+", ms=10)
        c = self.ax_sens
        self._loop_lines: dict[str, Any] = {}
        for i, (motor, col) in enumerate((("MG1", "tab:blue"), ("MG2", "tab:red"))):
            for kind, ls in (("est", "-"), ("exact", "--")):
                label = f"{motor}, {'estimates' if kind == 'est' else 'exact states'}"
                (self._loop_lines[f"nyq_{kind}{i + 1}"],) = b.plot([], [], color=col, ls=ls,
                                                                  lw=1, label=label)
                (self._loop_lines[f"sens_{kind}{i + 1}"],) = c.semilogx(
                    _LOOP_HZ, np.zeros_like(_LOOP_HZ), color=col, ls=ls, lw=1, label=label)
        b.set_xlim(-2.5, 1.5)
        b.set_ylim(-2.0, 2.0)
        b.set_xlabel("Re L")
        b.set_ylabel("Im L")
        b.set_title("Nyquist of f's loop at each motor (circle: |S| = 2)", fontsize=10)
        b.legend(fontsize=7, loc="lower left")
        b.grid(alpha=0.3)
        c.set_ylim(-30.0, 12.0)
        c.set_xlabel("frequency (Hz)")
        c.set_ylabel("|S| = |1/(1+L)| (dB)")
        c.set_title("sensitivity: through the estimator vs exact states", fontsize=10)
        c.grid(True, which="both", alpha=0.3)
        d = self.ax_trace
        (self.l_w_true,) = d.plot([], [], color="0.7", lw=2.2, label="truth")
        (self.l_w_est,) = d.plot([], [], color="tab:red", lw=0.8, label="estimate")
        d.set_xlabel("t (s)")
        d.set_ylabel("w_d - w_b (rad/s)")
        d.set_title("relative speed on the simulated start", fontsize=10)
        d.legend(fontsize=8, loc="lower left")
        d.grid(alpha=0.3)
        if self.session.has_trace:
            t, w = self.session.w_rel_true()
            self.l_w_true.set_data(t, w)  # the truth does not move: part of the background
            d.set_xlim(t[0], t[-1])
            lim = 1.6 * max(float(np.max(np.abs(w))), 1e-3)
            d.set_ylim(-lim, lim)
        # the numbers go to an HTML readout beside the controls: text in the figure would be
        # rendered by Agg on every redraw, the largest cost after the PNG encoding
        self._dynamic = (self.l_eig, self.l_track, *self._loop_lines.values(), self.l_w_est)

    # -- interaction --------------------------------------------------------------------------
    def _on_change(self, name: str) -> Any:
        def cb(change: dict[str, Any]) -> None:
            if self._hold:
                return
            val = change["new"]
            self.state = replace(self.state, **{name: int(val) if isinstance(val, int)
                                                else float(val)})
            self.redraw()
        return cb

    def set(self, **values: float) -> None:
        """Set controls by name (as a user would), redrawing once per control."""
        for k, v in values.items():
            self.controls[k].value = v

    def set_state(self, state: EstimatorState) -> None:
        """Move every control to ``state`` and redraw once (the **reset** button does this
        with the problem file's settings)."""
        self._hold = True
        try:
            for k, c in self.controls.items():
                c.value = getattr(state, k)
        finally:
            self._hold = False
        self.state = state
        self.redraw()

    def compute_margins(self) -> tuple[Any, Any] | str | None:
        """The **margins** button: loops.py's margins for the current state (kept)."""
        self.margins_html.value = "<i>computing margins...</i>"
        out = self.session.margins_for(self.state)
        self._show_margins()
        return out

    def _show_margins(self) -> None:
        got = self.session.margins_for(self.state, compute=False)
        if got is None:
            self.margins_html.value = (f"<i>margins for f = {self.state.f:.0f} on these "
                                       "settings: press the button</i>")
            return
        if isinstance(got, str):
            self.margins_html.value = f"<b>{got}</b>"
            return
        self.margins_html.value = margins_table(*got)

    def redraw(self) -> None:
        """Update every data-bearing artist for :attr:`state` and re-encode the figure
        (blitted over a background drawn once, as :class:`hevopt.widgets.TuningPanel`).

        BLAS runs on one thread meanwhile: every matrix here is small (at most 25 x 25, or
        12 x 1600), and a threaded OpenBLAS waits on its threads longer than it computes, ten
        times so on a busy machine (``benchmarks/bench_widgets.py``)."""
        from threadpoolctl import threadpool_limits

        t0 = time.perf_counter()
        with threadpool_limits(limits=1, user_api="blas"):
            if getattr(self, "_background", None) is None:
                self._draw_background()
            self._draw_data(self.state)
            self._show_margins()
        self.redraw_times_s.append(time.perf_counter() - t0)

    def _draw_background(self) -> None:
        from .widgets import blit_background

        self._canvas, self._background = blit_background(self.fig, self._dynamic)

    def _draw_data(self, s: EstimatorState) -> None:
        ses = self.session
        Ts = ses.sample_time_s
        est = ses.design_for(s)
        self.l_track.set_data([s.tracking_bandwidth_hz] * 2, [-0.05, 1.1])
        exact = ses.exact_response(round(s.f, 6))
        for i in range(2):
            self._set_loop(f"exact{i + 1}", exact[i])
        if isinstance(est, str):
            self.status.value = f"<b>{est}</b>"
            self.readout.value = ""
            self.l_eig.set_data([], [])
            for k, line in self._loop_lines.items():
                if "_est" in k:
                    line.set_data([], [])
            self.l_w_est.set_data([], [])
        else:
            self.status.value = ""
            fn, zeta = _eig_view(est.eigenvalues, Ts)
            self.l_eig.set_data(fn, zeta)
            rho = est.spectral_radius
            lines = [f"spectral radius {rho:.5f}, slowest time constant "
                     f"{-Ts / math.log(rho) * 1e3:.1f} ms, mean decay rate "
                     f"{mean_rate(est.eigenvalues, Ts):.0f} 1/s"]
            L = ses.loop_response(s.sensors(ses.base_sensors), s.noise(), round(s.f, 6))
            for i in range(2):
                self._set_loop(f"est{i + 1}", L[i])
            peaks = [float(np.max(1 / np.abs(1 + x))) for x in (*L, *exact)]
            lines.append(f"max |S| on the drawn grid: estimates {max(peaks[:2]):.3f}, exact "
                         f"states {max(peaks[2:]):.3f}")
            if ses.has_trace and not self.live_trace.value:
                self.l_w_est.set_data([], [])
                lines.append("estimate on the start: off")
            elif ses.has_trace:
                t, w = ses.w_rel_true()
                wh = ses.w_rel_for(s)
                self.l_w_est.set_data(t, wh)
                sel = t >= 0
                err = float(np.sqrt(np.mean((wh - w)[sel] ** 2)))
                lines.append(f"w_d - w_b rms error (t >= 0): {err:.4f} rad/s")
            self.readout.value = "<br>".join(lines)
        from .widgets import blit_png

        self.image.value = blit_png(self._canvas, self._background, self._dynamic, palette=True)

    def _set_loop(self, which: str, L: np.ndarray) -> None:
        self._loop_lines[f"nyq_{which}"].set_data(L.real, L.imag)
        self._loop_lines[f"sens_{which}"].set_ydata(-20 * np.log10(np.abs(1 + L)))

    def figure_data(self) -> dict[str, Any]:
        """What is drawn: the lines' data, by name (for tests and scripting)."""
        lines = {"eig": self.l_eig, "track": self.l_track, "w_true": self.l_w_true,
                 "w_est": self.l_w_est, **self._loop_lines}
        return {n: tuple(np.asarray(a, dtype=float).copy() for a in line.get_data())
                for n, line in lines.items()}


def margins_table(through: Any, exact: Any) -> str:
    """An HTML table of the worst-over-motors margins, through the estimator and exact."""
    def fmt(x: float | None, spec: str, scale: float = 1.0) -> str:
        return "none" if x is None else format(x * scale, spec)

    rows = [("gain margin (dB)", "gain_margin_db", ".2f", 1.0),
            ("phase margin (deg)", "phase_margin_deg", ".1f", 1.0),
            ("delay margin (ms)", "delay_margin_s", ".2f", 1e3),
            ("sensitivity peak", "sensitivity_peak", ".3f", 1.0)]
    body = "".join(f"<tr><td>{label}</td><td>{fmt(getattr(through, k), spec, sc)}</td>"
                   f"<td>{fmt(getattr(exact, k), spec, sc)}</td></tr>"
                   for label, k, spec, sc in rows)
    stable = (f"<tr><td>closed loop stable</td><td>{through.closed_loop_stable}</td>"
              f"<td>{exact.closed_loop_stable}</td></tr>")
    return ("<table><tr><th></th><th>estimates</th><th>exact states</th></tr>"
            f"{body}{stable}</table>")

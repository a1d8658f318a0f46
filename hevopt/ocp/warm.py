"""Warm-started re-solves of one torque OCP for many vehicles (a study's samples).

:class:`OCPResolver` holds a parametric NLP (:mod:`hevopt.ocp.plantparams`: the vehicle's
numbers are NLP parameters) built once, and the nominal vehicle's solution with the primal
and multipliers of its first solve. :meth:`OCPResolver.solve` solves the same OCP for another
vehicle on that NLP (nothing rebuilt, nothing compiled): its first solve starts from the
solution and multipliers of the nearest *anchor* with IPOPT's warm start, the polish follows
as in a cold solve (:func:`hevopt.ocp.solve_event_ocp`), and the solution is checked as a cold
one is (the solver's status; the caller re-simulates it with :func:`hevopt.ocp.resimulate` on
the NLP returned beside it).

Which start. A cold solve's free-time solve runs on the grid of the middle of the
cranking-time bounds, and its polish moves every node of the cranking phase to the controller
grid of the solution's cranking time. When that move is large (:data:`POLISHED_START_SHIFT`,
judged on the nominal), a car starts from its anchor's *polished* solution, and its free-time
solve runs on the grid that the anchor's cranking time fills with controller periods: the
nodes stay where they are, and the polish moves them by the few periods the car's cranking
time differs. On ``crank-ocp.toml`` this took the median re-solve from 10 to 5 iterations and
the anchors from 186 iterations to 26, every car ending at a lower objective. Otherwise a car
starts from its anchor's first (free-time) solve.

Anchors. How many iterations a warm start needs grows with how far the car is from the solution
it starts from, mostly in mass: on ``crank-ocp.toml`` at N = 1000, from the nominal alone, the
two cars within 1 % of its mass took 5 iterations, four others 6-31, and two (5 and 18 %
heavier) fell back to a cold solve (``benchmarks/bench_study.py``). The resolver therefore
keeps a lattice of anchors: the nominal vehicle with its numbers :data:`ANCHOR_KEYS` (its mass)
scaled by ``1 + k step`` (:data:`ANCHOR_STEP`, ``k`` an integer per key), each solved once per
worker when a car first needs it, from its neighbour towards the nominal, and a car starts from
the anchor nearest to it. An anchor's solution depends only on ``k``, a car's only on the car
and its anchor, so the results do not depend on the order the samples arrive in, nor on how
many workers share them.

Fallbacks. A warm start that needs more iterations than its options allow has left the
anchor's neighbourhood: it is tried again with larger bound pushes and first barrier parameter
(:data:`hevopt.ocp.transcription._RESOLVE`, in turn), then from the anchor's neighbour towards
the nominal; when those fail too, the sample is solved cold on the same NLP (from the
compensation strategy); when the vehicle differs in what the NLP folds in (its engine, gear
ratios, the event's timing), on an NLP built for it. After each re-solve the C heap's free
pages are handed back to the system (a worker's memory stays flat).
``stats["resolve"]`` of the solution records which, and why, its anchor and what the anchors
solved for it cost.

A study's worker keeps one resolver per base problem (:func:`hevopt.study.execute.worker_context`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from ..errors import NoSolutionError
from .phases import OCPSolveError, solve_phases, total_iterations
from .solve import OCPSolution, WarmStart, solve_event_ocp
from .transcription import _RESOLVE, EventNLP, build_event_nlp

if TYPE_CHECKING:
    from ..simulate import EventSetup
    from .problem import TorqueOCP, Transcription

__all__ = ["ANCHOR_KEYS", "ANCHOR_STEP", "BUILD_COUNT", "MAX_ANCHOR", "POLISHED_START_SHIFT",
           "Anchor", "OCPResolver", "polish_shift"]

BUILD_COUNT = {"parametric": 0, "rebuilt": 0}
"""NLPs this process built for resolvers: the parametric ones, and the ones a vehicle of
another structure needed (the tests count them)."""

ANCHOR_STEP = 1.0 / 15.0
"""Relative step of the anchor lattice (100 kg on the 1500 kg reference car): a car is at most
3.3 % of the nominal mass from its anchor (docs/speed.md has the steps measured)."""

ANCHOR_KEYS: tuple[str, ...] = ("mass_kg",)
"""The vehicle's numbers (:meth:`hevopt.params.VehicleParams.with_changes` names) the anchors
span. The mass: what moves a re-solve's iterations most. Spanning the half-shaft stiffness too
(``("mass_kg", "k_Ds")``, filled as cars need it) left the median on the benchmark's 8 cars
at 5 iterations at N = 1000 (from polished anchors), but solved 10 anchors instead of 5 (234
iterations against 26, one of them cold), and on the tests' small problem it gained nothing
(median 6.5 either way, from first solves): not the default (docs/speed.md)."""

POLISHED_START_SHIFT = 0.15
"""Re-solves start from their anchor's polished solution when the nominal's polish moved its
cranking phase by more than this fraction of its intervals (:func:`polish_shift`), else from
the anchor's first solve. Measured: ``crank-ocp.toml`` at N = 1000 (the middle of its bounds
0.525 s, the solution 0.430 s: 22 %) took a median of 5 iterations from the polished
solutions against 10 (8 cars, the anchors 26 iterations against 186); the tests' small start
(0.200 s against 0.182 s at 2 ms: 10 %) a median of 17 against 9 (15 cars), its free-time
solves leaving the polished anchor's cranking time for another local optimum."""

MAX_ANCHOR = 6
"""Anchors at most this many steps from the nominal (+/-40 % of its mass); a car further away
starts from the outermost one."""


@dataclass(frozen=True)
class Anchor:
    """A solved vehicle a re-solve starts from: the nominal with its mass scaled.

    Attributes
    ----------
    index
        ``k`` of the lattice, one integer per key of :data:`ANCHOR_KEYS` (all 0: the
        nominal).
    values
        Its numbers, by key.
    solution
        Its solution (``solution.start``: the first solve's primal and multipliers).
    iterations
        What solving it cost (0 for the nominal, solved when the resolver was built).
    mode
        How it was solved: ``nominal``, ``warm`` (from its neighbour) or ``cold``.
    """

    index: tuple[int, ...]
    values: dict[str, float]
    solution: OCPSolution
    iterations: int
    mode: str

    @property
    def start(self) -> WarmStart:
        """Its first solve's primal and multipliers."""
        assert self.solution.start is not None
        return self.solution.start

    def start_for(self, polished: bool) -> WarmStart:
        """What its cars start from: its polished solution when ``polished`` (and the
        cranking time is free), else :attr:`start`."""
        return (self.solution.polished if polished and self.solution.polished is not None
                else self.start)


@dataclass
class OCPResolver:
    """One torque OCP, built once, re-solved for many vehicles (see the module).

    Attributes
    ----------
    ocp, transcription
        What is solved and how (the same for every vehicle).
    nlp
        The parametric NLP, built on the nominal vehicle.
    nominal
        The nominal vehicle's solution (solved cold), the anchor ``k = 0``.
    anchor_step
        Relative step of the anchors (:data:`ANCHOR_STEP`); 0 starts every car from the
        nominal alone.
    anchor_keys
        The numbers the anchors span (:data:`ANCHOR_KEYS`).
    anchors
        The anchors solved so far, by index.
    polished_start
        Whether re-solves start from their anchor's polished solution (see the module);
        ``None``: decided from the nominal's polish when the resolver is built
        (:data:`POLISHED_START_SHIFT`).
    solves
        Re-solves so far by how they went (``warm``, ``cold``, ``rebuilt``).
    """

    ocp: TorqueOCP
    transcription: Transcription
    nlp: EventNLP
    nominal: OCPSolution
    anchor_step: float = ANCHOR_STEP
    anchor_keys: tuple[str, ...] = ANCHOR_KEYS
    anchors: dict[tuple[int, ...], Anchor] = field(default_factory=dict)
    polished_start: bool | None = None
    solves: dict[str, int] = field(default_factory=lambda: {"warm": 0, "cold": 0,
                                                             "rebuilt": 0})

    def __post_init__(self) -> None:
        if self.polished_start is None:
            self.polished_start = polish_shift(self.nlp, self.ocp, self.nominal) \
                > POLISHED_START_SHIFT
        zero = self._zero
        if zero not in self.anchors:
            v = self.nlp.setup.vehicle
            self.anchors[zero] = Anchor(index=zero, values={k: _leaf(v, k) for k in
                                                            self.anchor_keys},
                                        solution=self.nominal, iterations=0, mode="nominal")

    @property
    def _zero(self) -> tuple[int, ...]:
        return (0,) * len(self.anchor_keys)

    @classmethod
    def build(cls, ocp: TorqueOCP, setup: EventSetup, tr: Transcription, *,
              anchor_step: float = ANCHOR_STEP,
              anchor_keys: tuple[str, ...] = ANCHOR_KEYS) -> OCPResolver:
        """Build the parametric NLP on ``setup`` (nominal vehicle) and solve it there.

        Raises
        ------
        NoSolutionError
            When the nominal vehicle's OCP has no solution.
        """
        nlp = build_event_nlp(ocp, setup, tr, parametric=True)
        BUILD_COUNT["parametric"] += 1
        nominal = solve_event_ocp(ocp, setup, tr, nlp=nlp)
        return cls(ocp=ocp, transcription=tr, nlp=nlp, nominal=nominal,
                   anchor_step=anchor_step, anchor_keys=anchor_keys)

    def serves(self, ocp: TorqueOCP, tr: Transcription) -> bool:
        """Whether this resolver solves ``ocp`` with ``tr`` (else build another)."""
        return ocp == self.ocp and tr == self.transcription

    def nlp_for(self, setup: EventSetup) -> tuple[EventNLP, str | None]:
        """The NLP for ``setup``'s vehicle: this one with its numbers, or (with the reason)
        one built for it when it differs in what the NLP folds in."""
        try:
            return self.nlp.for_setup(setup), None
        except ValueError as exc:
            BUILD_COUNT["rebuilt"] += 1
            return build_event_nlp(self.ocp, setup, self.transcription), str(exc)

    # -- anchors ------------------------------------------------------------------------------
    def anchor_index(self, vehicle: Any) -> tuple[int, ...]:
        """The index of the anchor nearest to ``vehicle`` (:class:`hevopt.params.VehicleParams`)."""
        if self.anchor_step <= 0:
            return self._zero
        ref = self.anchors[self._zero].values
        return tuple(max(-MAX_ANCHOR, min(MAX_ANCHOR, int(round(
            (_leaf(vehicle, k) / ref[k] - 1.0) / self.anchor_step)))) for k in self.anchor_keys)

    def anchor(self, index: tuple[int, ...]) -> tuple[Anchor, int]:
        """Anchor ``index`` (solved now, with those between it and the nominal, when missing)
        and the iterations that solving took here. Its neighbour towards the nominal, which it
        starts from, has the last non-zero entry of ``index`` one step closer to 0."""
        if index in self.anchors:
            return self.anchors[index], 0
        parent = self._parent(index)
        assert parent is not None  # the nominal is always there
        prev, spent = self.anchor(parent)
        ref = self.anchors[self._zero].values
        values = {k: ref[k] * (1.0 + j * self.anchor_step)
                  for k, j in zip(self.anchor_keys, index, strict=True)}
        setup = self._anchor_setup(values)
        nlp = self.nlp.for_setup(setup)
        try:
            sol, mode, its, _ = self._warm_or_cold(setup, nlp, self._start(prev))
            anchor = Anchor(index=index, values=values, solution=sol, iterations=its, mode=mode)
        except NoSolutionError:
            # no solution there: its cars start from the neighbour
            anchor = replace(prev, index=index)
            its = 0
        self.anchors[index] = anchor
        return anchor, spent + its

    def _anchor_setup(self, values: dict[str, float]) -> EventSetup:
        from ..simulate import event_setup

        base = self.nlp.setup
        return event_setup(base.spec, base.vehicle.with_changes(**values))

    # -- solving ------------------------------------------------------------------------------
    def _warm_or_cold(self, setup: EventSetup, nlp: EventNLP, start: WarmStart,
                      progress: bool = False, fallback: WarmStart | None = None
                      ) -> tuple[OCPSolution, str, int, dict[str, Any]]:
        """Warm starts from ``start`` with the options of :data:`_RESOLVE` in turn, then from
        ``fallback`` (with the first options), then the cold solve; the solution, the mode,
        every iteration spent, and what to record."""
        failed: list[str] = []
        spent = 0
        info: dict[str, Any] = {}
        attempts = [(start, k) for k in range(len(_RESOLVE))]
        if fallback is not None:
            attempts.append((fallback, 0))
        for n, (begin, k) in enumerate(attempts):
            try:
                sol = solve_event_ocp(self.ocp, setup, self.transcription, nlp=nlp,
                                      progress=progress, start=begin, resolve=k)
                spent += sol.iterations
                if n == len(_RESOLVE):
                    info["start"] = "the anchor's neighbour towards the nominal"
                break
            except OCPSolveError as exc:
                failed.append(str(exc.solver_status))
                spent += total_iterations(exc.phases)
        else:
            # a warm start that fails says nothing about the sample: the cold solve decides
            info["reason"] = f"the warm starts failed ({', '.join(failed)})"
            info["warm_attempts"], info["warm_iterations"] = failed, spent
            sol = solve_event_ocp(self.ocp, setup, self.transcription, nlp=nlp,
                                  progress=progress)
            return sol, "cold", spent + sol.iterations, info
        if failed:
            info["warm_attempts"] = failed
        info["warm_iterations"] = spent
        return sol, "warm", spent, info

    def _start(self, anchor: Anchor) -> WarmStart:
        return anchor.start_for(bool(self.polished_start))

    def _parent(self, index: tuple[int, ...]) -> tuple[int, ...] | None:
        """The anchor ``index`` starts from: its last non-zero entry one step closer to 0
        (``None`` for the nominal)."""
        if not any(index):
            return None
        i = max(j for j, k in enumerate(index) if k)
        parent = list(index)
        parent[i] -= 1 if index[i] > 0 else -1
        return tuple(parent)

    def solve(self, setup: EventSetup, *, nlp: EventNLP | None = None,
              progress: bool = False) -> tuple[OCPSolution, EventNLP]:
        """The OCP solved for ``setup``'s vehicle, and the NLP it was solved on.

        ``nlp``: the one :meth:`nlp_for` gave for this setup (else it is asked here).

        Raises
        ------
        NoSolutionError
            When the vehicle's OCP has no solution (the cold solve's verdict, not the warm
            start's).
        """
        t0 = time.perf_counter()
        reason = None
        if nlp is None:
            nlp, reason = self.nlp_for(setup)
        info: dict[str, Any] = {}
        if reason is not None or not nlp.parametric:
            sol = solve_event_ocp(self.ocp, setup, self.transcription, nlp=nlp,
                                  progress=progress)
            mode = "rebuilt"
            info["reason"] = reason or "the NLP folds its vehicle in"
            info["iterations"] = sol.iterations
        else:
            ta = time.perf_counter()
            anchor, anchor_its = self.anchor(self.anchor_index(setup.vehicle))
            info.update(anchor={"index": list(anchor.index), **anchor.values},
                        anchor_iterations=anchor_its,
                        anchor_wall_time_s=time.perf_counter() - ta)
            parent = self._parent(anchor.index)
            sol, mode, its, more = self._warm_or_cold(
                setup, nlp, self._start(anchor), progress,
                fallback=None if parent is None else self._start(self.anchors[parent]))
            info.update(more)
            # every solver run for this vehicle: the failed warm starts and the one that
            # counts (the anchors it needed apart, in anchor_iterations)
            info["iterations"] = its
        self.solves[mode] += 1
        info.update(mode=mode, wall_time_s=time.perf_counter() - t0)
        info["phases"] = [p["phase"] for p in solve_phases(sol.stats)]
        _release_freed_memory()
        return replace(sol, stats={**sol.stats, "resolve": info}), nlp


def polish_shift(nlp: EventNLP, ocp: TorqueOCP, solution: OCPSolution) -> float:
    """How far a cold solve's polish moved the cranking phase: the intervals between the
    free-time solve's grid (the middle of the cranking-time bounds) and the controller grid
    of the solution, relative to the latter's (0 for a given cranking time)."""
    lo, hi = ocp.crank_time_s
    if solution.polished is None or hi <= lo:
        return 0.0
    first = nlp.grid(0.5 * (lo + hi), True).n_a
    final = nlp.grid(solution.polished.T_c or 0.0, False).n_a
    return abs(first - final) / max(final, 1)


def _leaf(vehicle: Any, name: str) -> float:
    """A named number of a vehicle (as :meth:`hevopt.params.VehicleParams.with_changes`
    names them)."""
    for group in (vehicle.gear_set, vehicle.inertia, vehicle.compliance, vehicle.engine):
        if name in group.__dataclass_fields__:
            return float(getattr(group, name))
    raise KeyError(f"no vehicle parameter named {name!r}")


def _libc() -> Any:
    name = ctypes.util.find_library("c")
    try:
        lib = ctypes.CDLL(name) if name else None
    except OSError:  # pragma: no cover - no C library to load
        return None
    return lib if lib is not None and hasattr(lib, "malloc_trim") else None


_LIBC = _libc()


def _release_freed_memory() -> None:
    """Hand the heap's free pages back to the system (glibc's ``malloc_trim``): each solve's
    factorisation work space is freed but kept by the allocator, so a worker's resident memory
    stayed at the high-water mark of its largest solves (the anchors', the cold ones): 50 MB
    less at N = 1000 with this (docs/speed.md)."""
    if _LIBC is not None:
        _LIBC.malloc_trim(0)

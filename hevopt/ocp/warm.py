"""Warm-started re-solves of one torque OCP for many vehicles (a study's samples).

:class:`OCPResolver` holds a parametric NLP (:mod:`hevopt.ocp.plantparams`: the vehicle's
numbers are NLP parameters) built once, and the nominal vehicle's solution with the primal
and multipliers of its first solve. :meth:`OCPResolver.solve` solves the same OCP for another
vehicle on that NLP (nothing rebuilt, nothing compiled): its first solve starts from the
nominal solution and multipliers with IPOPT's warm start, the polish follows as in a cold solve
(:func:`hevopt.ocp.solve_event_ocp`), and the solution is checked as a cold one is (the
solver's status; the caller re-simulates it with :func:`hevopt.ocp.resimulate` on the NLP
returned beside it). A warm start that needs more iterations than its options allow has left
the nominal's neighbourhood: it is tried again with larger bound pushes and first barrier
parameter (:data:`hevopt.ocp.transcription._RESOLVE`, in turn); when those fail too, the sample
is solved cold on the same NLP (from the compensation strategy); when the vehicle differs in
what the NLP folds in (its engine, gear ratios, the event's timing), on an NLP built for it.
``stats["resolve"]`` of the solution records which, and why.

A study's worker keeps one resolver per base problem (:func:`hevopt.study.execute.worker_context`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from .phases import OCPSolveError, solve_phases, total_iterations
from .solve import OCPSolution, solve_event_ocp
from .transcription import _RESOLVE, EventNLP, build_event_nlp

if TYPE_CHECKING:
    from ..simulate import EventSetup
    from .problem import TorqueOCP, Transcription

__all__ = ["BUILD_COUNT", "OCPResolver"]

BUILD_COUNT = {"parametric": 0, "rebuilt": 0}
"""NLPs this process built for resolvers: the parametric ones, and the ones a vehicle of
another structure needed (the tests count them)."""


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
        The nominal vehicle's solution (solved cold), the warm start of every re-solve.
    solves
        Re-solves so far by how they went (``warm``, ``cold``, ``rebuilt``).
    """

    ocp: TorqueOCP
    transcription: Transcription
    nlp: EventNLP
    nominal: OCPSolution
    solves: dict[str, int] = field(default_factory=lambda: {"warm": 0, "cold": 0,
                                                             "rebuilt": 0})

    @classmethod
    def build(cls, ocp: TorqueOCP, setup: EventSetup, tr: Transcription) -> OCPResolver:
        """Build the parametric NLP on ``setup`` (nominal vehicle) and solve it there.

        Raises
        ------
        NoSolutionError
            When the nominal vehicle's OCP has no solution.
        """
        nlp = build_event_nlp(ocp, setup, tr, parametric=True)
        BUILD_COUNT["parametric"] += 1
        nominal = solve_event_ocp(ocp, setup, tr, nlp=nlp)
        return cls(ocp=ocp, transcription=tr, nlp=nlp, nominal=nominal)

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
        else:
            failed: list[str] = []
            spent = 0
            sol = None
            for k in range(len(_RESOLVE)):
                try:
                    sol = solve_event_ocp(self.ocp, setup, self.transcription, nlp=nlp,
                                          progress=progress, start=self.nominal.start,
                                          resolve=k)
                    spent += sol.iterations
                    break
                except OCPSolveError as exc:
                    failed.append(str(exc.solver_status))
                    spent += total_iterations(exc.phases)
            mode = "warm"
            if failed:
                info["warm_attempts"] = failed
            info["warm_iterations"] = spent
            if sol is None:
                # a warm start that fails says nothing about the sample: the cold solve decides
                info["reason"] = f"the warm starts failed ({', '.join(failed)})"
                sol = solve_event_ocp(self.ocp, setup, self.transcription, nlp=nlp,
                                      progress=progress)
                mode = "cold"
        self.solves[mode] += 1
        info.update(mode=mode, wall_time_s=time.perf_counter() - t0)
        # every solver run for this vehicle: the failed warm starts and the one that counts
        info["iterations"] = (info["warm_iterations"] if mode == "warm"
                              else info.get("warm_iterations", 0) + sol.iterations)
        info["phases"] = [p["phase"] for p in solve_phases(sol.stats)]
        return replace(sol, stats={**sol.stats, "resolve": info}), nlp

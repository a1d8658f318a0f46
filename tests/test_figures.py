"""Figures that read at a glance: legends clear of the labelled points, the resonance peaks
marked, a flat Pareto front drawn flat, no paper figure numbers in the titles of any vehicle's
plots; and the event table's columns line up with their units."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend
from matplotlib.text import Annotation

import catalogue_baseline
from conftest import PROBLEMS

FIG_NUMBER = re.compile(r"\bFigs?\.\s*\d")


# ---------------------------------------------------------------------------------------------
# helpers: what is drawn where, in display pixels

def _drawn(fig):
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _legends(fig) -> list[Legend]:
    out = [a.get_legend() for a in fig.axes if a.get_legend() is not None]
    return out + list(fig.legends)


def _labels(fig, renderer):
    """(text, bbox) of every visible, non-empty text drawn in an axes: annotations and labels
    placed on the data (not titles, tick or axis labels, nor the legends' own texts)."""
    out = []
    for ax in fig.axes:
        for t in ax.texts:
            if t.get_visible() and t.get_text().strip():
                out.append((t, t.get_window_extent(renderer)))
    return out


def _marked_points(fig) -> list[tuple[str, np.ndarray]]:
    """Display coordinates of the points drawn with a marker (peaks, chosen gains, fronts)."""
    out = []
    for ax in fig.axes:
        for ln in ax.lines:
            if ln.get_marker() in (None, "None", "", " ") or not ln.get_visible():
                continue
            xy = np.column_stack([np.asarray(ln.get_xdata(), float),
                                  np.asarray(ln.get_ydata(), float)])
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            if xy.size:
                out.append((ln.get_label(), ax.transData.transform(xy)))
    return out


def overlaps(fig, r=None) -> list[str]:
    """What each legend covers: a text label's box or a marked point (in pixels, 1 px slack).
    ``r``: the renderer of a figure drawn already."""
    r = r or _drawn(fig)
    found = []
    for leg in _legends(fig):
        box = leg.get_window_extent(r).expanded(1.0, 1.0).padded(-1.0)
        for t, tb in _labels(fig, r):
            if box.overlaps(tb):
                found.append(f"legend covers the label {t.get_text()!r}")
            if isinstance(t, Annotation):
                xy = t.axes.transData.transform(t.xy)
                if box.contains(*xy):
                    found.append(f"legend covers the point of {t.get_text()!r}")
        for label, pts in _marked_points(fig):
            inside = [p for p in pts if box.contains(*p)]
            if inside:
                found.append(f"legend covers {len(inside)} point(s) of {label!r}")
    return found


def titles(fig) -> list[str]:
    out = [a.get_title(loc) for a in fig.axes for loc in ("left", "center", "right")]
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    return [t for t in out if t]


def _annotation(fig, start: str) -> Annotation:
    found = [t for a in fig.axes for t in a.texts
             if isinstance(t, Annotation) and t.get_text().startswith(start)]
    assert len(found) == 1, [t.get_text() for a in fig.axes for t in a.texts]
    return found[0]


# ---------------------------------------------------------------------------------------------
# the overlap check itself

def test_the_overlap_check_sees_a_legend_over_a_label_and_over_a_point():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], color="k", label="a line")
    ax.plot([0.95], [0.95], "o", label="a peak")
    ax.annotate("here", (0.9, 0.9))
    ax.legend(loc="upper right")
    found = overlaps(fig)
    assert any("label 'here'" in f for f in found) and any("'a peak'" in f for f in found)
    ax.legend(loc="lower right")
    assert overlaps(fig) == []


# ---------------------------------------------------------------------------------------------
# Bode figures of an analysis, on the reference vehicle and on another one

def _other_vehicle(tmp: Path) -> Path:
    """The reference vehicle renamed, with twice-stiff half-shafts: its peak moves to ~8 Hz."""
    text = (PROBLEMS / "reference-vehicle.toml").read_text()
    text = text.replace('name = "reference-vehicle"', 'name = "stiff-shafts"', 1)
    text, n = re.subn(r"^k_Ds = [0-9.]+", "k_Ds = 20000.0", text, count=1, flags=re.M)
    assert n == 1
    (tmp / "stiff.toml").write_text(text)
    return tmp / "stiff.toml"


@pytest.fixture(scope="module")
def analyses(tmp_path_factory):
    """The recorded reference analysis (as read from its JSON) and a live one of another
    vehicle."""
    from hevopt.api import solve
    from hevopt.kinds.analysis_records import AnalysisResult

    ref = AnalysisResult.from_json(catalogue_baseline.upgraded(
        catalogue_baseline.load("paper-two-mass")))
    tmp = tmp_path_factory.mktemp("stiff")
    _other_vehicle(tmp)
    (tmp / "a.toml").write_text('kind = "analysis"\nvehicle = "stiff.toml"\n'
                                "[feedback]\nf = 150.0\n")
    other = solve(tmp / "a.toml")
    assert other.two_mass.peak_hz > 7.0  # not the reference's 5.44 Hz
    return {"reference": ref, "stiff-shafts": other}


@pytest.mark.parametrize("vehicle", ["reference", "stiff-shafts"])
@pytest.mark.parametrize("closed", [False, True], ids=["open", "closed"])
def test_analysis_bode_legend_clear_of_the_peaks(analyses, vehicle, closed):
    from hevopt.plots.analysis import bode_figure

    r = analyses[vehicle]
    fig = bode_figure(r, closed=closed)
    rend = _drawn(fig)
    assert overlaps(fig, rend) == []
    ax = fig.axes[0]
    op = _annotation(fig, "open-loop peak")
    assert f"{r.two_mass.peak_hz:.2f} Hz" in op.get_text()
    assert op.xy == pytest.approx((r.two_mass.peak_hz, 20 * math.log10(r.two_mass.peak_gain)))
    # the label is inside the axes, not over the title
    assert ax.get_window_extent(rend).contains(*op.get_window_extent(rend).p1)
    if closed:
        cl = r.closed_loop
        cp = _annotation(fig, "closed-loop peak")
        assert f"{cl.peak_hz:.2f} Hz" in cp.get_text()
        assert cp.xy == pytest.approx((cl.peak_hz, 20 * math.log10(cl.peak_gain)))
        assert any(len(ln.get_xdata()) == 1 and ln.get_xdata()[0] == pytest.approx(cl.peak_hz)
                   for ln in ax.lines)  # a marker on the closed-loop peak
    assert not any(FIG_NUMBER.search(t) for t in titles(fig)), titles(fig)


# ---------------------------------------------------------------------------------------------
# the Pareto front

def _front(peaks, times=(0.35, 0.5, 0.7), unsolved=()):
    from types import SimpleNamespace

    from hevopt.kinds.ocp_records import ParetoRow
    from hevopt.records import Status

    rows = [ParetoRow(crank_time_s=T, status=Status.SOLVED, solver_status="Solve_Succeeded",
                      peak_abs_accel=p, mg1_peak_power_w=25.6e3 + 10 * i,
                      battery_peak_power_w=20.1e3 - 50 * i)
            for i, (T, p) in enumerate(zip(times, peaks, strict=True))]
    rows += [ParetoRow(crank_time_s=T, status=Status.NO_SOLUTION,
                       solver_status="Infeasible_Problem_Detected", message="infeasible")
             for T in unsolved]
    return SimpleNamespace(pareto=tuple(rows), event="start")


def test_a_flat_pareto_front_is_drawn_flat():
    """A front 0.24 % apart (0.004030-0.004040 m/s^2, as a robust plan gives) spans a sliver of
    its axis, which reaches down to zero; the legends cover no point."""
    import dataclasses

    from hevopt.kinds.ocp import OCPResult
    from hevopt.plots.ocp import pareto_figure

    r = OCPResult.from_json(catalogue_baseline.upgraded(catalogue_baseline.load("crank-ocp")))
    flat = (0.004030, 0.004040, 0.004035)
    rows = tuple(dataclasses.replace(row, peak_abs_accel=v)
                 for row, v in zip(r.pareto, flat, strict=True))
    r = dataclasses.replace(r, pareto=rows)
    peaks = np.array([row.peak_abs_accel for row in r.pareto if row.solved])
    assert peaks.size == 3
    fig = pareto_figure(r)
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo <= 0.0 and hi >= peaks.max()
    assert np.ptp(peaks) / (hi - lo) < 0.02  # drawn flat: < 2 % of the axis' height
    assert (hi - lo) >= 0.5 * peaks.max()
    assert overlaps(fig) == []
    assert not any(FIG_NUMBER.search(t) for t in titles(fig))
    assert "0.25 % apart" in ax.get_title()


def test_a_steep_front_and_missing_points_still_read():
    from hevopt.plots.ocp import pareto_figure

    fig = pareto_figure(_front([0.02, 0.008, 0.004], unsolved=(0.25,)))
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo <= 0.0 and hi >= 0.02
    assert overlaps(fig) == []
    labels = [t.get_text() for leg in _legends(fig) for t in leg.get_texts()]
    assert "no solution" in labels


# ---------------------------------------------------------------------------------------------
# gain-tuning figures (a live tuning: the plot data is not in result.json)

@pytest.fixture(scope="module")
def tuned_other(tmp_path_factory):
    from hevopt.api import solve

    tmp = tmp_path_factory.mktemp("tuned")
    _other_vehicle(tmp)
    (tmp / "t.toml").write_text(
        'kind = "gain-tuning"\nvehicle = "stiff.toml"\nmethod = "root-locus"\n'
        'objective = "min-gain"\n[requirements]\nmax_overshoot = 0.05\n'
        "max_settling_time_s = 0.25\n[discrete]\nsample_time_s = 0.001\ndelay_samples = 1\n")
    return solve(tmp / "t.toml")


@pytest.mark.slow
def test_tuning_figures_of_another_vehicle(tuned_other):
    from hevopt.plots.tuning import bode_figure, root_locus_figure, step_figure

    r = tuned_other
    for make in (bode_figure, root_locus_figure, step_figure):
        fig = make(r)
        assert overlaps(fig) == [], make.__name__
        assert not any(FIG_NUMBER.search(t) for t in titles(fig)), (make.__name__, titles(fig))
    fig = bode_figure(r)
    cp = _annotation(fig, "closed-loop peak")
    assert cp.xy == pytest.approx((r.closed_loop.peak_hz,
                                   20 * math.log10(r.closed_loop.peak_gain)))


@pytest.mark.slow
def test_the_tuning_panel_titles_carry_no_paper_figure_numbers(tmp_path):
    pytest.importorskip("ipywidgets")
    from hevopt.params import load_vehicle
    from hevopt.widgets import TuningPanel, TuningSession

    panel = TuningPanel(TuningSession(load_vehicle(_other_vehicle(tmp_path))),
                        gains_path=tmp_path / "gains.json")
    names = titles(panel.fig)
    assert len(names) == 4 and not any(FIG_NUMBER.search(t) for t in names), names


# ---------------------------------------------------------------------------------------------
# the event table of the summary

def _event_result(stem: str):
    from hevopt.kinds.event import EventResult

    doc = catalogue_baseline.upgraded(catalogue_baseline.load(stem))
    doc["stats"].update(wall_time_s=1.0, real_time_factor=1.0)  # left out of the baseline
    return EventResult.from_json(doc)


def _table(text: str) -> list[str]:
    lines = text.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("event strategy"))
    end = next((j for j in range(i + 2, len(lines))
                if not re.match(r"  (start|stop) ", lines[j])), len(lines))
    return lines[i:end]


def _right_edges(line: str) -> list[int]:
    """Where each cell ends (the unit "N m" is one cell)."""
    return [m.end() for m in re.finditer(r"\S+", line.replace("N m", "N_m"))]


def test_event_table_units_line_up_and_paper_only_where_given():
    from hevopt.kinds.event import summary

    r = _event_result("paper-start-stop")
    head, units, *rows = _table(summary(r))
    # every unit ends where its column's header ends; the rows' numbers too
    edges = _right_edges(head)[2:]
    assert _right_edges(units) == edges
    for row in rows:
        assert set(_right_edges(row)[2:]) <= set(edges), row
    # the paper's value where it gives one, blank (not "-") where not
    col = head.index("paper") + len("paper")
    for ev, by in r.runs.items():
        paper = r.paper.of_event(ev)
        for name in by:
            row = next(x for x in rows if x.split()[:2] == [ev, name])
            cell = row[col - 5:col].strip()
            assert cell == (f"{paper[name]:.2f}" if name in paper else ""), row
            assert " - " not in row
    assert "blank: not in the paper" in summary(r)


def test_event_table_leaves_the_paper_column_out_when_the_problem_gives_none():
    import dataclasses

    from hevopt.kinds.event import summary
    from hevopt.kinds.event_records import PaperRecord

    r = _event_result("engine-start-event")
    assert "paper" in _table(summary(r))[0].split()
    bare = dataclasses.replace(r, paper=PaperRecord(source=None, metric="peak_abs_accel"))
    head, units, *rows = _table(summary(bare))
    assert "paper" not in head.split() and "paper:" not in summary(bare)
    assert _right_edges(units) == _right_edges(head)[2:]
    assert all(_right_edges(row)[2:] == _right_edges(head)[2:] for row in rows)

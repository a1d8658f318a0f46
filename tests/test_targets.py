"""The ``[targets]`` table: only the limits a file sets are checked and summarised."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from conftest import PROBLEMS
from hevopt.cli import main
from hevopt.errors import ProblemError
from hevopt.kinds.targets import NO_TARGETS, Limits, ocp_feedback_targets
from hevopt.problem import load_problem

VEHICLE = PROBLEMS / "reference-vehicle.toml"


def _compare(tmp_path, body: str, strategies: str = '"compensation_feedback"') -> object:
    p = tmp_path / "c.toml"
    p.write_text(f'kind = "compare"\nvehicle = "{VEHICLE.as_posix()}"\nevents = ["start"]\n'
                 f'strategies = [{strategies}]\n'
                 + ('[strategy.compensation_feedback]\ngain_f = 275.0\n'
                    if '"compensation_feedback"' in strategies else "")
                 + ('[strategy.ocp_feedback]\ngain_f = 275.0\n' if "ocp_feedback" in strategies
                    else "") + body)
    return p


def _m(x: float) -> SimpleNamespace:
    return SimpleNamespace(peak_abs_accel=x)


def test_no_targets_table_checks_nothing(tmp_path):
    spec = load_problem(_compare(tmp_path, "")).spec
    assert spec.targets == NO_TARGETS and "targets" not in spec.to_dict()
    rob = {"ocp_feedback": {"nominal": _m(0.3)}, "compensation_feedback": {"nominal": _m(0.2)}}
    assert ocp_feedback_targets(None, rob) == {}


def test_the_files_limits_make_the_rule(tmp_path):
    p = _compare(tmp_path, "[targets.ocp_feedback]\nnominal_max_m_s2 = 0.15\n"
                 "nominal_ratio_max = 0.5\nperturbed_ratio_max = 1.0\n",
                 strategies='"compensation_feedback", "ocp_feedback"')
    lim = load_problem(p).spec.targets.ocp_feedback
    assert lim == Limits(nominal_max_m_s2=0.15, nominal_ratio_max=0.5, perturbed_ratio_max=1.0)
    rob = {"ocp_feedback": {"nominal": _m(0.09), "k_b+20%": _m(0.25), "mass+15%": _m(0.31)},
           "compensation_feedback": {"nominal": _m(0.2), "k_b+20%": _m(0.3),
                                     "mass+15%": _m(0.3)}}
    t = ocp_feedback_targets(lim, rob, {})
    # nominal: min(0.15, 0.5 x 0.2) = 0.1
    assert t["nominal"].met and "0.5 x compensation_feedback's 0.2000 = 0.1000" in t["nominal"].rule
    assert t["k_b+20%"].met and not t["mass+15%"].met
    assert "0.25" not in t["k_b+20%"].rule  # no absolute limit set on perturbed plants
    failed = ocp_feedback_targets(lim, rob, {"ocp_feedback": {"nominal": "stalled"}})
    assert not failed["nominal"].met and failed["nominal"].failed_goal == ("ocp_feedback",)
    # only nominal limits: perturbed plants carry no target
    only = ocp_feedback_targets(Limits(nominal_max_m_s2=0.15), rob, {})
    assert set(only) == {"nominal"}


@pytest.mark.parametrize("body, strategies, key", [
    ("[targets.ocp_feedback]\nnominal_max_m_s2 = 0.1\n", '"compensation_feedback"',
     "targets.ocp_feedback"),
    ("[targets.ocp_feedback]\n", '"compensation_feedback", "ocp_feedback"',
     "targets.ocp_feedback.nominal_max_m_s2"),
    ("[targets.ocp_feedback]\nnominal_max = 0.1\n", '"compensation_feedback", "ocp_feedback"',
     "targets.ocp_feedback.nominal_max"),
    ("[targets.ocp_feedback]\nnominal_max_m_s2 = -0.1\n",
     '"compensation_feedback", "ocp_feedback"', "targets.ocp_feedback.nominal_max_m_s2"),
    ("[targets.observer]\nnominal_max_m_s2 = 0.1\n", '"compensation_feedback"',
     "targets.observer"),
    ("[targets.observer]\nperturbed_ratio_max = 0.6\n", '"compensation_observer"',
     "targets.observer.perturbed_ratio_max"),
    ("[targets.lmi_feedback]\nestimator_ratio_max = 1.25\n", '"compensation_feedback"',
     "targets.lmi_feedback"),
    ("[targets]\nobserverr = 1\n", '"compensation_feedback"', "targets.observerr"),
])
def test_bad_targets_name_the_key(tmp_path, body, strategies, key):
    with pytest.raises(ProblemError) as e:
        load_problem(_compare(tmp_path, body, strategies))
    assert e.value.key == key


def test_a_bad_target_exits_2_from_the_cli(tmp_path, capsys):
    p = _compare(tmp_path, "[targets.ocp_feedback]\nnominal_max_m_s2 = 0.1\n")
    assert main(["solve", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "targets.ocp_feedback" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_the_catalogue_sets_the_targets_it_checks():
    for name in ("crank-ocp", "stop-ocp", "paper-start-stop"):
        t = load_problem(PROBLEMS / f"{name}.toml").spec.targets
        assert t.ocp_feedback == Limits(0.15, 0.5, 0.25, 1.0), name
    t = load_problem(PROBLEMS / "observer-start-stop.toml").spec.targets
    assert t.observer == Limits(nominal_max_m_s2=0.10, perturbed_max_m_s2=0.20,
                                perturbed_ratio_max=0.6)
    assert t.lmi_estimator_ratio_max == 1.25

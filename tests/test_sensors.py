"""The sensor models: the [sensors] table, resolvers, the crank's tooth wheel, the wheel speed,
the accelerometer, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hevopt.errors import ProblemError
from hevopt.sensors import (
    IDEAL,
    AccelerometerSpec,
    CrankWheelSpec,
    SensorSet,
    default_sensors,
    measure,
    parse_sensors,
    sensor_noise,
    with_perturbation,
)

I01, I02 = 3.0, -2.2941
TS = 1e-3


def _run(s: SensorSet, w_e: np.ndarray, *, theta0: float = 0.5, running: bool = False,
         w_w: float = 27.8, a_x: float = 0.0, w1: float = 300.0, w2: float = -100.0
         ) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    n = w_e.size
    t = TS * np.arange(n)
    theta = theta0 + np.concatenate([[0.0], np.cumsum(0.5 * TS * (w_e[1:] + w_e[:-1]))])
    sig = {"theta_e": theta, "w_e": w_e, "w_mg1": np.full(n, w1), "w_mg2": np.full(n, w2),
           "w_w": np.full(n, w_w), "a_x": np.full(n, a_x)}
    m = measure(s, t, sig, i01=I01, i02=I02, theta_pc0=theta0, engine_running=running)
    return t, m, theta


# --- the table ------------------------------------------------------------------------------

def test_ideal_default_and_a_table():
    assert parse_sensors("ideal", "p.toml") is IDEAL
    assert parse_sensors(None, "p.toml") == default_sensors()
    assert parse_sensors("default", "p.toml") == SensorSet()
    s = parse_sensors({"seed": 7, "mg1_resolver": {"bits": 14, "offset_deg": 1.0},
                       "crank_wheel": {"teeth": 36, "missing": 1},
                       "accelerometer": {"bias_m_s2": 0.05}}, "p.toml")
    assert s.seed == 7 and s.mg1.bits == 14 and s.mg2.bits == 12
    assert s.mg1.offset_rad == pytest.approx(math.radians(1.0))
    assert (s.crank.teeth, s.crank.missing) == (36, 1)
    assert s.accelerometer.enabled and s.accelerometer.bias_m_s2 == 0.05


@pytest.mark.parametrize("value, key, allowed", [
    ("exact", "sensors", "allowed: 'ideal'"),
    ({"mg1_resolver": {"bits": 3}}, "sensors.mg1_resolver.bits", ">= 6"),
    ({"crank_wheel": {"teeth": 60, "missing": 30}}, "sensors.crank_wheel.missing", "<= 15"),
    ({"wheel_speed": {"tooth": 48}}, "sensors.wheel_speed.tooth", ""),
    ({"accelerometer": {"noise_density": -1.0}}, "sensors.accelerometer.noise_density", ">= 0"),
])
def test_bad_tables_name_the_key(value, key, allowed):
    with pytest.raises(ProblemError) as e:
        parse_sensors(value, "p.toml")
    assert e.value.key == key and allowed in e.value.allowed


# --- the models -----------------------------------------------------------------------------

def test_resolver_angles_are_counts_and_the_speed_is_tracked():
    s = SensorSet(mg1=SensorSet().mg1, seed=1)
    _, m, _ = _run(s, np.full(400, 100.0), running=True)
    q = s.mg1.count_rad
    assert np.allclose(m["theta_mg1"] / q, np.round(m["theta_mg1"] / q), atol=1e-6)
    # a constant speed is tracked to well below a count per sample once settled
    late = slice(100, None)
    assert abs(np.mean(m["w_mg1"][late]) - 300.0) < 0.05
    assert abs(np.mean(m["w_mg2"][late]) + 100.0) < 0.05
    # the angle itself: the true one (from the carrier's at rest, the ring at 0) within counts
    true = (1 - I01) * 0.5 + 300.0 * TS * np.arange(400)
    assert np.max(np.abs(m["theta_mg1"] - true)) < 3 * q


def test_crank_edges_skip_the_gap_and_a_dropped_edge():
    w = 2 * math.pi * 10.0  # 600 rpm: one revolution in 100 ms
    n = 1000
    nominal = CrankWheelSpec()
    _, m, theta = _run(SensorSet(), np.full(n, w), theta0=0.001, running=True)
    revs = (theta[-1] - theta[0]) / (2 * math.pi)
    edges = m["crank_edge"].sum()
    assert edges == pytest.approx(revs * (nominal.teeth - nominal.missing), abs=2)
    err = m["theta_e"] - theta
    assert np.max(np.abs(err)) < nominal.pitch_rad
    assert abs(np.mean(m["w_e"][20:]) - w) < 0.01 * w
    dropped = with_perturbation(SensorSet(), dropped_edge=10)
    _, md, _ = _run(dropped, np.full(n, w), theta0=0.001, running=True)
    assert md["crank_edge"].sum() == pytest.approx(edges - revs, abs=1)


def test_crank_reads_the_rest_position_until_two_edges():
    w = np.concatenate([np.zeros(50), np.linspace(0.0, 20.0, 250)])
    _, m, theta = _run(SensorSet(), w, theta0=math.pi / 2)
    first = int(np.argmax(m["crank_synced"] > 0))
    assert first > 50
    assert np.all(m["theta_e"][:50] == pytest.approx(math.pi / 2))
    assert np.all(m["w_e"][:first] == 0.0)
    assert np.max(np.abs(m["theta_e"] - theta)) < 2 * CrankWheelSpec().pitch_rad


def test_wheel_speed_from_edges_and_the_accelerometer_bias():
    s = SensorSet(accelerometer=AccelerometerSpec(enabled=True, bias_m_s2=0.1,
                                                  noise_density=0.0))
    _, m, _ = _run(s, np.full(300, 50.0), running=True, w_w=27.8, a_x=0.3)
    assert np.max(np.abs(m["w_w"] - 27.8)) < 0.01
    assert m["a_x"][-1] == pytest.approx(0.4, abs=1e-6)
    _, m0, _ = _run(SensorSet(), np.full(300, 50.0), running=True, a_x=0.3)
    assert np.all(m0["a_x"] == 0.0)  # no accelerometer by default


def test_noise_is_seeded():
    a = sensor_noise(SensorSet(seed=3), 100, TS)
    assert np.array_equal(a, sensor_noise(SensorSet(seed=3), 100, TS))
    assert not np.array_equal(a, sensor_noise(SensorSet(seed=4), 100, TS))
    _, m1, _ = _run(SensorSet(seed=3), np.full(200, 40.0), running=True)
    _, m2, _ = _run(SensorSet(seed=3), np.full(200, 40.0), running=True)
    assert all(np.array_equal(m1[k], m2[k]) for k in m1)

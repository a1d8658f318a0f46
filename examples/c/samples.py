"""Sensor-like samples for examples/c/main.c, one line a sample on standard output.

Each line is ``w_mg1 w_mg2 w_wheel T_mg1_ref T_mg2_ref dT_E`` (rad/s, rad/s, rad/s, N m, N m,
N m), at the gains file's sample time: a 30 km/h cruise while the engine cranks to 1000 rpm, a
decaying 5.44 Hz shuffle on the differential, motor references that sometimes exceed the motors'
peak torques, and an engine ripple at the 4-cylinder firing order at 1000 rpm. Synthetic, not a
measurement: it exercises every part of the example (feedback, compensation, saturation).

    python examples/c/samples.py results/paper-gain-tuning/gains.json > samples.txt
"""

from __future__ import annotations

import argparse

import numpy as np


def samples(gains_path: str, n: int = 3000, seed: int = 11) -> np.ndarray:
    """The rows ``w_mg1 w_mg2 w_wheel T_mg1_ref T_mg2_ref dT_E`` for the vehicle of a gains
    file (its gear ratios and sample time), ``n`` samples."""
    from hevopt.gains import load_gains
    from hevopt.models.gearset import gearset_kinematics

    gains = load_gains(gains_path)
    act = gains.actuation
    rng = np.random.default_rng(seed)
    t = np.arange(n) * gains.discrete.sample_time_s
    w_b = 8.333 / 0.3 + 0.01 * rng.normal(size=n)            # 30 km/h on 0.3 m wheels
    shuffle = 0.8 * np.sin(2 * np.pi * 5.44 * t) * np.exp(-1.5 * t)
    w_r = act.eta * (w_b + shuffle)                           # ring speed (rad/s)
    w_pc = 104.7 * np.clip(t / 1.0, 0.0, 1.0)                 # carrier: rest to 1000 rpm in 1 s
    w_mg1, w_mg2 = (np.array(v).ravel() for v in
                    gearset_kinematics().map(n)(act.i01, act.i02, w_pc[None, :], w_r[None, :]))
    T1 = 190.0 * np.sin(2 * np.pi * 1.3 * t)
    T2 = 30.0 + 420.0 * np.cos(2 * np.pi * 0.7 * t)
    dT_E = 60.0 * np.sin(2 * np.pi * 33.3 * t)
    return np.column_stack([w_mg1, w_mg2, w_b, T1, T2, dT_E])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gains", help="the gains.json the controller was exported from")
    ap.add_argument("-n", type=int, default=3000, help="samples (default 3000: 3 s at 1 kHz)")
    args = ap.parse_args()
    for row in samples(args.gains, args.n):
        print(" ".join(repr(float(v)) for v in row))


if __name__ == "__main__":
    main()

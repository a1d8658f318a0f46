"""The vehicle file's keys (:func:`hevopt.params.parse_vehicle`,
:func:`hevopt.vehicle_params.parse_plant`); the sources of the reference vehicle's numbers are
in ``problems/reference-vehicle.toml`` beside each value."""

from __future__ import annotations

from ._build import key
from .key import Varies

_ALL_OR_NONE = "with the other plant tables: all of powertrain, mounts, mount_damping, body, " \
               "suspension, or none"

VEHICLE_KEYS = (
    key("", "name", "string", "", Varies("the file's name"), "names the vehicle in results"),
    key("", "gear_set", "table", description="the compound (Ravigneaux) planetary set and the "
        "reduction to the differential"),
    key("gear_set", "Z_R", "number", "teeth", description="ring gear's tooth number",
        positive=True),
    key("gear_set", "Z_S1", "number", "teeth", description="small sun's (MG1) tooth number",
        positive=True),
    key("gear_set", "Z_S2", "number", "teeth", description="large sun's (MG2) tooth number",
        positive=True),
    key("gear_set", "counter_gear", "number", "-",
        description="speed ratio ring -> counter shaft", positive=True),
    key("gear_set", "final_drive", "number", "-",
        description="speed ratio reducer shaft -> differential", positive=True),
    key("", "inertia", "table", description="rotating inertias, the vehicle's mass and wheel "
        "radius"),
    key("inertia", "J_S1", "number", "kg m^2", description="MG1 rotor + small sun",
        positive=True),
    key("inertia", "J_S2", "number", "kg m^2", description="MG2 rotor + large sun",
        positive=True),
    key("inertia", "J_R", "number", "kg m^2", description="ring + counter drive gear",
        positive=True),
    key("inertia", "J_Rd", "number", "kg m^2", description="reducer shaft gears",
        positive=True),
    key("inertia", "J_PC", "number", "kg m^2", description="carrier + pinions", positive=True),
    key("inertia", "J_e", "number", "kg m^2", description="crank, flywheel, damper primary",
        positive=True),
    key("inertia", "J_Ti", "number", "kg m^2", description="the four wheels and tyres",
        positive=True),
    key("inertia", "mass_kg", "number", "kg", description="vehicle mass (J_Bd = m r_w^2)",
        positive=True),
    key("inertia", "wheel_radius_m", "number", "m", description="wheel rolling radius",
        positive=True),
    key("", "compliance", "table", description="stiffness and damping, at the differential "
        "except the torsional damper's"),
    key("compliance", "k_Ti", "number", "N m/rad", description="tyre torsional stiffness",
        positive=True),
    key("compliance", "c_Ti", "number", "N m s/rad", description="tyre torsional damping",
        positive=True),
    key("compliance", "k_Ds", "number", "N m/rad", description="half-shaft stiffness (the "
        "reference vehicle's one calibrated number)", positive=True),
    key("compliance", "c_Ds", "number", "N m s/rad", description="half-shaft damping",
        positive=True),
    key("compliance", "k_Dp", "number", "N m/rad", description="torsional damper stiffness "
        "(engine side)", positive=True),
    key("compliance", "c_Dp", "number", "N m s/rad", description="torsional damper damping",
        nonnegative=True),
    key("", "engine", "table", description="four-stroke engine: the cranking and stopping "
        "excitation"),
    key("engine", "cylinders", "integer", "", description="number of cylinders (evenly fired)",
        lo=1, hi=16),
    key("engine", "bore_m", "number", "m", description="cylinder bore", positive=True),
    key("engine", "stroke_m", "number", "m", description="piston stroke", positive=True),
    key("engine", "conrod_m", "number", "m", description="connecting-rod length",
        positive=True),
    key("engine", "compression_ratio", "number", "-", description="geometric compression "
        "ratio", lo=1.5),
    key("engine", "ivc_deg_abdc", "number", "deg", description="intake valve closing, crank "
        "degrees after bottom dead centre", lo=0.0, hi=150.0),
    key("engine", "intake_pressure_pa", "number", "Pa", description="manifold pressure while "
        "cranking (absolute; near ambient)", positive=True),
    key("engine", "polytropic_exponent", "number", "-", description="n of p V^n = const "
        "during compression and expansion", lo=1.0, hi=1.67),
    key("engine", "reciprocating_mass_kg", "number", "kg", description="oscillating mass per "
        "cylinder (piston, pin, rings, small end)", nonnegative=True),
    key("engine", "friction_breakaway_nm", "number", "N m", description="static (breakaway) "
        "friction torque at rest", nonnegative=True),
    key("engine", "friction_coulomb_nm", "number", "N m", description="speed-independent "
        "running friction", nonnegative=True),
    key("engine", "friction_viscous_nms", "number", "N m s/rad", description="viscous "
        "friction coefficient", nonnegative=True),
    key("engine", "friction_stribeck_rad_s", "number", "rad/s", description="speed over which "
        "breakaway decays to running friction", positive=True),
    key("engine", "idle_speed_rpm", "number", "rpm", description="idle speed, at which the "
        "engine is fired", positive=True),
    key("engine", "combustion_mean_nm", "number", "N m", description="mean indicated torque "
        "after ignition at idle, balancing friction", nonnegative=True),
    key("engine", "firing_ripple_nm", "number", "N m", description="amplitude of the "
        "firing-order ripple after ignition, on top of the motored gas torque",
        nonnegative=True),
    key("engine", "firing_peak_deg_atdc", "number", "deg", 30.0, "crank angle after each "
        "firing TDC where the firing ripple peaks (default: peak combustion torque 20-40 deg "
        "ATDC, assumption)", lo=0.0, hi=90.0),
    key("engine", "friction_smoothing_rad_s", "number", "rad/s", 0.5, "speed scale of the "
        "smooth sign tanh(w/w_s) regularising friction at rest (numerical, not physics)",
        positive=True),
    key("engine", "idle_manifold_pressure_pa", "number", "Pa", None, "manifold pressure at "
        "idle (absolute); not set: the manifold stays at intake_pressure_pa at every speed",
        positive=True),
    *(k for m in ("mg1", "mg2") for k in (
        key("", m, "table", description=f"motor-generator {m.upper()}: torque and power "
            "envelope, speed limit, torque response"),
        key(m, "peak_torque_nm", "number", "N m", description="peak torque", positive=True),
        key(m, "peak_power_w", "number", "W", description="peak mechanical power",
            positive=True),
        key(m, "max_speed_rpm", "number", "rpm", description="speed limit", positive=True),
        key(m, "efficiency", "number", "-", description="mean motor + inverter efficiency",
            lo=0.01, hi=1.0),
        key(m, "torque_time_constant_s", "number", "s", description="first-order lag of the "
            "current loop", positive=True),
        key(m, "torque_rate_limit_nm_s", "number", "N m/s", description="torque slew-rate "
            "limit", positive=True))),
    key("", "battery", "table", description="the battery"),
    key("battery", "power_limit_w", "number", "W", description="limit on the sum of both "
        "motors' electrical power", positive=True),
    key("", "powertrain", "table", "", Varies(_ALL_OR_NONE), "the vehicle plant: the "
        "powertrain (engine + transaxle) as one rigid body, rotors included"),
    key("powertrain", "mass_kg", "number", "kg", description="its mass", positive=True),
    key("powertrain", "Jxx", "number", "kg m^2", description="principal inertia about x "
        "(vehicle axes, its CG)", positive=True),
    key("powertrain", "Jyy", "number", "kg m^2", description="principal inertia about y (the "
        "crank axis), rotors locked to the housing", positive=True),
    key("powertrain", "Jzz", "number", "kg m^2", description="principal inertia about z",
        positive=True),
    key("powertrain", "cg_m", "numbers", "m", description="its CG relative to the body's "
        "(x forward, y left, z up)", length=3),
    key("", "mounts", "tables", "", (), "the engine mounts (each a three-axis rubber spring "
        "between powertrain and body); " + _ALL_OR_NONE),
    key("mounts[]", "name", "string", "", description="its name (e.g. top_right)",
        max_length=40),
    key("mounts[]", "position_m", "numbers", "m", description="elastic centre relative to "
        "the powertrain's CG", length=3),
    key("mounts[]", "orientation_deg", "numbers", "deg", description="Euler angles [a, b, c] "
        "of its local u, v, w axes (Rz(c) Ry(b) Rx(a))", length=3),
    key("mounts[]", "static_stiffness_n_per_mm", "numbers", "N/mm", description="stiffness "
        "along u, v, w for the deflection under the powertrain's weight", length=3,
        positive=True),
    key("mounts[]", "dynamic_stiffness_n_per_mm", "numbers", "N/mm", description="stiffness "
        "along u, v, w for vibration", length=3, positive=True),
    key("", "mount_damping", "table", "", Varies(_ALL_OR_NONE), "the mounts' hysteretic "
        "damping as an equivalent viscous damper"),
    key("mount_damping", "loss_factor", "number", "-", description="loss factor eta: c = eta "
        "k_dynamic / (2 pi f_ref)", lo=0.0, hi=1.0),
    key("mount_damping", "reference_frequency_hz", "number", "Hz", description="f_ref, where "
        "the equivalent damping is exact", positive=True),
    key("", "body", "table", "", Varies(_ALL_OR_NONE), "the sprung body (without the "
        "powertrain and the unsprung masses)"),
    key("body", "mass_kg", "number", "kg", description="sprung mass without the powertrain",
        positive=True),
    key("body", "roll_inertia_kgm2", "number", "kg m^2", description="roll inertia about its "
        "CG", positive=True),
    key("body", "pitch_inertia_kgm2", "number", "kg m^2", description="pitch inertia about "
        "its CG", positive=True),
    key("body", "cg_to_front_axle_m", "number", "m", description="CG to front axle",
        positive=True),
    key("body", "cg_to_rear_axle_m", "number", "m", description="CG to rear axle",
        positive=True),
    key("body", "track_front_m", "number", "m", description="front track width",
        positive=True),
    key("body", "track_rear_m", "number", "m", description="rear track width", positive=True),
    key("body", "cg_height_above_wheel_centre_m", "number", "m", description="height of its "
        "CG above the wheel centres"),
    key("body", "seat_position_m", "numbers", "m", description="the seat point where the body's "
        "acceleration is reported, from its CG", length=3),
    key("", "suspension", "table", "", Varies(_ALL_OR_NONE), "per-corner suspension and tyre "
        "(corners FL, FR, RL, RR)"),
    key("suspension", "spring_n_per_m", "numbers", "N/m", description="wheel rate, body to "
        "wheel, per corner", length=4, positive=True),
    key("suspension", "damper_ns_per_m", "numbers", "N s/m", description="suspension damping "
        "per corner", length=4),
    key("suspension", "tyre_n_per_m", "numbers", "N/m", description="tyre vertical stiffness, "
        "wheel to ground, per corner", length=4, positive=True),
    key("suspension", "tyre_damping_ns_per_m", "numbers", "N s/m", description="tyre damping "
        "per corner", length=4),
    key("suspension", "unsprung_mass_kg", "numbers", "kg", description="unsprung mass per "
        "corner", length=4, positive=True),
)
"""Every key of a vehicle file."""

"""Catalogue files too slow for the fast tier (each solves for minutes): the tests that solve
every file in problems/ run these in the slow tier only."""

SLOW_CATALOGUE = ("fleet-start-stop.toml", "fleet-ocp.toml", "fleet-crank-ocp.toml",
                  "vehicle-modes.toml", "observer-start-stop.toml", "observer-design.toml",
                  "observer-vehicle.toml")
"""fleet-start-stop: 512 samples x 6 simulations (about 5 min on 2 cores); fleet-ocp: two OCP
solves and 64 samples x 2 simulations; fleet-crank-ocp: a torque OCP at N = 1000 re-solved for
16 samples (about 90 s); vehicle-modes: the identification against the paper's
Table 3 (about 20 s); observer-start-stop: 156 simulations with the sensors and estimators in
the loop (about 3 min); observer-design: an LMI solve and four loops' margins (about 40 s);
observer-vehicle: 86 simulations on the vehicle plant with the sensors (about 40 s).
problems/fleet-tiny.toml (8 samples) stays fast."""

"""Estimators designed on hevopt's models: the chain's state and the engine's ripple.

:mod:`hevopt.estimation.chain` is the stationary Kalman filter of the torsional chain on the
sensors of :mod:`hevopt.sensors`; :mod:`hevopt.estimation.ripple` the engine-order harmonic
estimator of the ripple the controller's engine model misses; :mod:`hevopt.estimation.loops`
the loop margins of the loops that close through them. python-control, scipy and CasADi are
imported inside the functions.
"""

"""Symbolic (CasADi) models: gear set, driveline, engine excitation."""

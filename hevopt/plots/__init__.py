"""Figures, built from results only (``matplotlib.figure.Figure``, no pyplot)."""

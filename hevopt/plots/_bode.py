"""The resonance peaks of a Bode magnitude panel, marked and labelled where no legend goes."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["mark_peaks"]

_HEADROOM_DB = 9.0
"""Space above the open-loop peak (dB) for its label."""
_BOX = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85}
"""Behind a label: a curve that passes under it stays readable."""


def _db(gain: float) -> float:
    return 20.0 * math.log10(gain)


def mark_peaks(ax: Any, open_peak: tuple[float | None, float],
               closed_peak: tuple[float | None, float] | None) -> None:
    """Mark the open-loop and (if given) closed-loop resonance peaks ``(Hz, gain)`` of a
    magnitude panel in dB, each with a dot and its frequency; a peak of ``None`` Hz (none in
    the band) is not marked. Call before the legend, whose ``"best"`` place then avoids them.

    The open-loop label sits above its peak (the axis gets headroom for it), the closed-loop
    label below its own, where both curves have fallen away from the resonance.
    """
    hz, gain = open_peak
    if hz is not None:
        ax.plot([hz], [_db(gain)], "o", color="k", ms=5)
        ax.annotate(f"open-loop peak {hz:.2f} Hz", (hz, _db(gain)), textcoords="offset points",
                    xytext=(0, 8), ha="center", va="bottom", fontsize=8, bbox=_BOX)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, max(hi, _db(gain) + _HEADROOM_DB))
    if closed_peak is not None and closed_peak[0] is not None:
        chz, cgain = closed_peak
        ax.plot([chz], [_db(cgain)], "o", color="tab:red", ms=5)
        ax.annotate(f"closed-loop peak\n{chz:.2f} Hz", (chz, _db(cgain)),
                    textcoords="offset points", xytext=(0, -18), ha="center", va="top",
                    fontsize=8, color="tab:red", bbox=_BOX,
                    arrowprops={"arrowstyle": "-", "color": "tab:red", "lw": 0.6,
                                "shrinkA": 0, "shrinkB": 3})

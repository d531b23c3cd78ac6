"""The subject values markerflow accepts: one home for the bounds every layer checks (the
session file, the enhancer, scaling, the height estimate, the API and its database)."""

from __future__ import annotations

from typing import Final

#: Stature in metres: a child to the tallest adults; outside it, a unit is likely wrong.
HEIGHT_RANGE_M: Final[tuple[float, float]] = (0.5, 2.5)
#: Body mass in kilograms.
MASS_RANGE_KG: Final[tuple[float, float]] = (10.0, 300.0)

"""Values that are allowed but most likely a mistake: one warning line each, the same for a run and a campaign.

``iqv-cosim`` prints them for its scenario; ``iqv-sweep`` (and :func:`orchestrator.campaign.run_campaign`) for
the base and for every factor that writes such a value (:func:`orchestrator.campaign.checks.value_warnings`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

#: |psi0| above this is taken for degrees given by mistake [rad]
PSI0_LIMIT = 2 * math.pi


def psi0_warning(psi0: float, where: str = "x0") -> str | None:
    """A heading of more than 2 pi in magnitude: most likely degrees (None: nothing to say)."""
    if abs(psi0) <= PSI0_LIMIT:
        return None
    return (f"{where}: |psi0| = {abs(psi0):g} rad is more than 2 pi; psi0 is in radians (pi/4 or 0.785 for "
            f"45 deg; {psi0:g} deg would be {math.radians(psi0):.4g} rad)")


def model_error_warning(model_error: float, where: str = "model error") -> str | None:
    """A model error of 1 or more: most likely a percentage given for a fraction (None: nothing to say)."""
    if model_error < 1.0:  # (<= -1 is an error of the plan)
        return None
    return (f"{where} {model_error:g}: the controller's nominal inertia and drag are {1 + model_error:g} x the "
            "plant's; the option takes a fraction (0.2 for +20 %)")


def scenario_warnings(x0: Sequence[float] | None, model_error: float, where: str = "") -> list[str]:
    """The warnings of one scenario's values (``where`` prefixes each line, e.g. ``"base: "``)."""
    out = [psi0_warning(x0[2]) if x0 is not None else None, model_error_warning(model_error)]
    return [where + w for w in out if w]

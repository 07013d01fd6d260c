"""Results as JSON: null for what is undefined, and no NaN or infinity reported."""

from __future__ import annotations

import math

from twomass.cli.options import BadInput

__all__ = ["check_finite", "first_non_finite", "undefined_as_null"]


def first_non_finite(value, where: str = ""):
    """The key path of the first NaN or infinity in a result (dicts and lists), or None."""
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, list | tuple):
        items = ((f"[{i}]", v) for i, v in enumerate(value))
    else:
        return where if isinstance(value, float) and not math.isfinite(value) else None
    for key, v in items:
        found = first_non_finite(
            v, f"{where}.{key}" if where and not str(key).startswith("[") else f"{where}{key}"
        )
        if found is not None:
            return found
    return None


def undefined_as_null(value):
    """JSON says null, never NaN (:func:`twomass.storage.runs.undefined_as_null`; a residual after
    ``tf`` of a run cut short before it is not defined)."""
    from twomass.storage.runs import undefined_as_null

    return undefined_as_null(value)


def check_finite(out: dict, what: str) -> None:
    """Refuse to report a result holding NaN or infinity (a degenerate plant or profile): exit, no output."""
    bad = first_non_finite(out)
    if bad is not None:
        raise BadInput(
            f"{what}: the result is not finite ({bad} is NaN or infinite): the plant or the profile is "
            "degenerate for this step (check J1, J2, k and the torques); nothing reported"
        )

"""Length units of meshes and label volumes.

cellmesh stores bare coordinates; a unit travels beside them (in ``cellmesh mesh``'s options, the
report and the provenance). Two units are known, the ones cell segmentations come in: nanometres
(``"nm"``) and micrometres (``"um"``; ``"µm"`` and ``"μm"`` are accepted and mean the same).
"""

from __future__ import annotations

from .exceptions import InvalidArgumentError

__all__ = ["UNITS", "normalize_unit", "unit_factor", "unit_label"]

#: unit name → length in metres
UNITS: dict[str, float] = {"nm": 1e-9, "um": 1e-6}

_ALIASES = {"nm": "nm", "nanometre": "nm", "nanometer": "nm", "um": "um", "µm": "um", "μm": "um",
            "micrometre": "um", "micrometer": "um", "micron": "um"}


def normalize_unit(unit: str) -> str:
    """``"nm"`` or ``"um"`` for any accepted spelling; :class:`InvalidArgumentError` otherwise."""
    u = _ALIASES.get(str(unit).strip().lower()) if unit is not None else None
    if u is None:
        raise InvalidArgumentError(f"unknown length unit {unit!r}: use nm or um (µm)")
    return u


def unit_factor(source: str, target: str) -> float:
    """The factor that turns lengths in ``source`` into lengths in ``target`` (nm → um: 0.001)."""
    s, t = normalize_unit(source), normalize_unit(target)
    if s == t:
        return 1.0
    return UNITS[s] / UNITS[t]


def unit_label(unit: str) -> str:
    """How a unit is printed for people: ``nm`` or ``µm``."""
    return {"nm": "nm", "um": "µm"}[normalize_unit(unit)]

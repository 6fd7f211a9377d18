"""The units of a drawing's request: the drawing's ``$INSUNITS``, the sidecar's ``units`` and
``--units``, and the factors between them.

The request is in the unit ``--units`` names, else the sidecar's ``units``, else the
drawing's own (the coordinates as drawn). The drawing's coordinates are converted from its
``$INSUNITS`` to the request's unit, and the sidecar's lengths from its ``units``; a unit
asked of a unitless drawing (``$INSUNITS`` 0) is refused, naming both.
"""

from __future__ import annotations

from dataclasses import dataclass

from service.cad.errors import CadError

LENGTH_UNITS = {"mm": 4, "cm": 5, "dm": 14, "m": 6, "km": 7, "in": 1, "ft": 2, "yd": 10, "mi": 3}
"""The units ``--units`` and the sidecar's ``units`` accept, as DXF ``$INSUNITS`` codes."""

_NAMES = {code: name for name, code in LENGTH_UNITS.items()}


@dataclass(frozen=True)
class Units:
    """How lengths are converted: ``factor`` from drawing to request units, ``sidecar`` from
    the sidecar's to the request's; ``drawing_unit`` and ``request_unit`` are short names
    ("mm", "" when unknown); ``statement`` says it in one line."""

    factor: float
    sidecar: float
    drawing_unit: str
    request_unit: str
    statement: str


def drawing_unit_text(code: int) -> str:
    """``mm ($INSUNITS 4)``, ``unitless ($INSUNITS 0)``."""
    from ezdxf import units

    name = _NAMES.get(code) or (units.unit_name(code) or "an unknown unit").lower()
    return f"{'unitless' if code == 0 else name} ($INSUNITS {code})"


def resolve_units(code: int, flag: str | None, sidecar: str | None, where: str) -> Units:
    """The Units of a drawing with ``$INSUNITS`` ``code``, ``--units`` ``flag`` and the
    sidecar's ``units`` (``where`` names the sidecar). Raises CadError."""
    for value, origin in ((flag, "--units"), (sidecar, f"units in the sidecar {where}")):
        if value is not None and value not in LENGTH_UNITS:
            raise CadError(
                f"units: unknown unit {value!r} ({origin}); known: {', '.join(LENGTH_UNITS)}"
            )
    drawn = drawing_unit_text(code)
    drawing_unit = _NAMES.get(code, "")
    wanted = flag or sidecar
    if wanted is None:
        how = "lengths as drawn" if code == 0 else "coordinates as drawn"
        statement = f"units: the drawing's, {drawn}: {how}; the sidecar gives no units"
        return Units(1.0, 1.0, drawing_unit, drawing_unit, statement)
    origin = "--units" if flag else "the sidecar's units"
    if code == 0:
        raise CadError(
            f"units: the drawing has no unit ($INSUNITS 0, unitless), so it cannot be converted "
            f"to {wanted} ({origin}): set $INSUNITS in the drawing or leave out {origin}"
        )
    factor = _factor(code, LENGTH_UNITS[wanted], f"the drawing's {drawn} to {wanted} ({origin})")
    from_sidecar = 1.0 if sidecar is None else _factor(LENGTH_UNITS[sidecar], LENGTH_UNITS[wanted])
    statement = f"units: the drawing is in {drawn}, the request in {wanted} ({origin})"
    if factor != 1:
        statement += f": the drawing's coordinates x {factor:g}"
    if sidecar is not None and from_sidecar != 1:
        statement += f", the sidecar's {sidecar} lengths x {from_sidecar:g}"
    return Units(factor, from_sidecar, drawing_unit, wanted, statement)


def _factor(source: int, target: int, what: str = "") -> float:
    from ezdxf import units

    try:
        return float(units.conversion_factor(units.InsertUnits(source), units.InsertUnits(target)))
    except (TypeError, ValueError, KeyError):
        raise CadError(f"units: cannot convert {what}") from None

"""Plan requests from CAD drawings (DXF), drawn as CAD users draw them.

service.cad.reading puts the request together (sidecar, options, units, postures);
service.cad.entities reads the walls' layer (blocks exploded, curves flattened);
service.cad.sides joins the pieces into the tunnel's sides and orders the walls from the
geometry; service.cad.postures snaps posture points to walls; service.cad.units converts.
"""

from service.cad.errors import CadError
from service.cad.reading import (
    CAD_FIELDS,
    DEFAULT_LAYER,
    CadOptions,
    CadReading,
    is_drawing,
    read_drawing,
    read_request,
    sidecar_path,
)
from service.cad.units import LENGTH_UNITS

__all__ = [
    "CAD_FIELDS",
    "DEFAULT_LAYER",
    "LENGTH_UNITS",
    "CadError",
    "CadOptions",
    "CadReading",
    "is_drawing",
    "read_drawing",
    "read_request",
    "sidecar_path",
]

"""Units at the file boundary.

Code works in SI (m, s, rad, Pa, m^3/s, W). Files written by people use degrees for
angles — converted to radians at load by the annotated types below, with range
checks written in degrees so that messages quote what the person typed. A few file
fields carry the unit in their name (``bore_mm``, ``pump_flow_lpm``,
``relief_pressure_bar``, ``engine_power_kw``); they hold that unit and are
converted with the factors here when the runtime objects are built.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import AfterValidator, Field

MM = 1e-3  #: metres per millimetre
LPM = 1.0 / 60000.0  #: m^3/s per litre per minute
BAR = 1e5  #: pascals per bar
KW = 1e3  #: watts per kilowatt


def to_radians(value: float) -> float:
    """``math.radians`` as a Python function: pydantic reads a validator's signature when a model is built, and a
    C builtin's by tokenizing its text signature (0.4 ms a field, 20 times over for a machine file)."""
    return math.radians(value)


#: An angle written in degrees in a file, radians once loaded.
Degrees = Annotated[float, Field(json_schema_extra={"unit": "deg"}), AfterValidator(to_radians)]


def degrees(ge: float | None = None, le: float | None = None, *, gt: float | None = None,
            lt: float | None = None) -> Any:
    """A degrees field with bounds in degrees, converted to radians after the check."""
    bounds = {k: v for k, v in dict(ge=ge, le=le, gt=gt, lt=lt).items() if v is not None}
    return Annotated[float, Field(json_schema_extra={"unit": "deg"}, **bounds), AfterValidator(to_radians)]

"""LandXML 1.2 surfaces (TINs): the format survey and machine-control software exchange designs in.

A design or a survey comes as one or more ``<Surface>`` elements of a LandXML file::

    <LandXML xmlns="http://www.landxml.org/schema/LandXML-1.2" version="1.2">
      <Units><Metric linearUnit="meter" .../></Units>
      <CoordinateSystem epsgCode="25832" .../>            (optional)
      <Surfaces>
        <Surface name="design">
          <Definition surfType="TIN">
            <Pnts><P id="1">5247000.000 465000.000 312.400</P> ...</Pnts>
            <Faces><F>1 2 3</F> <F i="1">2 3 4</F> ...</Faces>
          </Definition>
        </Surface>
      </Surfaces>
    </LandXML>

What this module reads, and how:

* **A point is "northing easting elevation"** — LandXML's order (y x z), not x y z: the
  text of ``<P>`` is three numbers, the *northing first*. :class:`TinSurface` holds them as
  ``(easting, northing, elevation)`` columns, in metres.
* **Units.** ``<Units><Metric linearUnit=...>`` (``meter``, ``millimeter``, ``centimeter``,
  ``kilometer``) or ``<Units><Imperial linearUnit=...>`` (``foot`` = 0.3048 m, ``USSurveyFoot``
  = 1200/3937 m, ``inch``): coordinates and elevations are converted to metres. A file without
  ``<Units>`` is read as metres.
* **Faces** name three points by their ``id`` (1-based in the files surveying software
  writes; any positive integers are taken). ``<F i="1">`` is an *invisible* face — outside the
  surface's boundary or in a hole — and is skipped. A face whose corners lie on one line has no
  area and is dropped.
* **Surfaces** are chosen by ``name``; a file of one surface needs none. Only TIN surfaces
  (``surfType="TIN"``) are read; a grid surface is refused.
* **Namespace-agnostic**: elements are matched by their local name, whatever namespace or
  prefix the file uses; everything outside ``Units``, ``CoordinateSystem`` and the surfaces'
  points and faces (alignments, breaklines, source data) is passed over.
* **Safe**: parsed with expat, streaming; a file that declares entities (``<!ENTITY``, the
  "billion laughs") is refused at the declaration, and external entities are never fetched.

Every mistake is a :class:`LandXmlError` with the line (and column) in the file where it is:
XML that is not well formed, a surface the file lacks (with a did-you-mean of those it has), a
grid surface, a surface with no faces, a face naming a point the surface lacks, a point id given
twice, a point that is not three finite numbers, an unknown unit.

:class:`TinHeights` evaluates a surface's heights at any grid points at once (linear on each
triangle, NaN off the surface) over the file's own faces — a TIN's faces are the surveyor's, not a
Delaunay triangulation of its points — in numpy alone (faces bucketed on a uniform grid, barycentric
tests of each query's candidates), so reading a design needs no plotting library. :func:`write_landxml`
writes surfaces (the samples under ``missions/landxml/``).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable
from xml.parsers import expat

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: metres per linear unit, by the names LandXML 1.2 gives them (``linearUnit``)
LINEAR_UNITS = {
    "meter": 1.0, "millimeter": 1e-3, "centimeter": 1e-2, "kilometer": 1e3,
    "foot": 0.3048, "USSurveyFoot": 1200.0 / 3937.0, "inch": 0.0254,
}
#: largest file read [bytes]: a 1-million-triangle TIN is about 60 MB
MAX_FILE_BYTES = 256 << 20
NAMESPACE = "http://www.landxml.org/schema/LandXML-1.2"


class LandXmlError(ValueError):
    """A mistake in a LandXML file, where it is: ``file``, 1-based ``line`` and ``column``, the element path.

    ``kind`` is ``"surface"`` when the file is fine but lacks the surface asked for (the mistake is the
    name asked for, which the mission loader points at), ``"file"`` otherwise.
    """

    def __init__(self, message: str, file: str, line: int, column: int = 1, element: tuple[str, ...] = (),
                 kind: str = "file"):
        self.message, self.file, self.line, self.column = message, file, line, column
        self.element, self.kind = tuple(element), kind
        super().__init__(f"{file}:{line}:{column}: {message}")


@dataclass(frozen=True, eq=False)
class TinSurface:
    """A TIN in metres: ``points`` ``(n, 3)`` as (easting, northing, elevation), ``faces`` ``(m, 3)`` 0-based
    indices into them (visible faces only), ``ids`` ``(n,)`` the file's point ids."""

    name: str
    points: FloatArray
    faces: IntArray
    ids: IntArray | None = None
    #: where the surface is: its file and the line of its <Surface> element (0 for one made in code)
    file: str = ""
    line: int = 0
    #: the EPSG code of the file's <CoordinateSystem>, when it names one
    epsg: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", np.asarray(self.points, dtype=float).reshape(-1, 3))
        object.__setattr__(self, "faces", np.asarray(self.faces, dtype=np.int64).reshape(-1, 3))
        if self.ids is None:
            object.__setattr__(self, "ids", np.arange(1, len(self.points) + 1, dtype=np.int64))


# ----------------------------------------------------------------------------- reading


@dataclass
class _SurfaceText:
    """One <Surface> as the parser met it: raw point and face texts with their lines."""

    name: str
    line: int
    column: int
    wanted: bool
    surf_type: str | None = None
    definition_line: int = 0
    point_text: list[str] = field(default_factory=list)
    point_ids: list[str | None] = field(default_factory=list)
    point_lines: list[int] = field(default_factory=list)
    face_text: list[str] = field(default_factory=list)
    face_hidden: list[bool] = field(default_factory=list)
    face_lines: list[int] = field(default_factory=list)


class _Reader:
    """Streams a file through expat, keeping only the parts a TIN needs."""

    def __init__(self, file: str, wanted: str | None):
        self.file, self.wanted = file, wanted
        self.stack: list[str] = []
        self.surfaces: list[_SurfaceText] = []
        self.units: tuple[str, str, int] | None = None  # (system, linearUnit, line)
        self.epsg: tuple[str, int] | None = None
        self.surfaces_line = 1
        self.root: str | None = None
        self._buffer: list[str] | None = None
        self.parser = expat.ParserCreate()
        p = self.parser
        p.buffer_text = True
        p.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
        p.StartElementHandler = self._start
        p.EndElementHandler = self._end
        p.CharacterDataHandler = self._text
        p.EntityDeclHandler = self._entity
        p.ExternalEntityRefHandler = self._external

    def error(self, message: str, line: int | None = None, column: int | None = None, kind: str = "file") -> LandXmlError:
        line = self.parser.CurrentLineNumber if line is None else line
        column = self.parser.CurrentColumnNumber + 1 if column is None else column
        return LandXmlError(message, self.file, line, column, tuple(self.stack), kind)

    def _entity(self, name: str, *args: Any) -> None:
        raise self.error(f"declares the entity {name!r}: a LandXML file may not declare entities (they can expand a "
                         f"small file to gigabytes)")

    def _external(self, *args: Any) -> int:
        raise self.error("refers to an external entity: a LandXML file may not (nothing is fetched)")

    def _start(self, name: str, attrs: dict[str, str]) -> None:
        local = name.rpartition(":")[2]
        parent = self.stack[-1] if self.stack else None
        self.stack.append(local)
        line, column = self.parser.CurrentLineNumber, self.parser.CurrentColumnNumber + 1
        if parent is None:
            self.root = local
            if local != "LandXML":
                raise self.error(f"not a LandXML file: its root element is <{name}>, not <LandXML>")
            return
        if local in ("Metric", "Imperial") and parent == "Units":
            self.units = (local, attrs.get("linearUnit", "meter" if local == "Metric" else "foot"), line)
        elif local == "CoordinateSystem" and parent == "LandXML" and attrs.get("epsgCode"):
            self.epsg = (attrs["epsgCode"], line)
        elif local == "Surfaces":
            self.surfaces_line = line
        elif local == "Surface" and parent == "Surfaces":
            name_ = attrs.get("name", "")
            self.surfaces.append(_SurfaceText(name_, line, column, self.wanted is None or name_ == self.wanted))
        elif not self.surfaces or not self.surfaces[-1].wanted:
            return
        elif local == "Definition" and self.stack[-2:] == ["Surface", "Definition"]:
            surface = self.surfaces[-1]
            surface.surf_type, surface.definition_line = attrs.get("surfType"), line
        elif local == "P" and self.stack[-4:] == ["Surface", "Definition", "Pnts", "P"]:
            surface = self.surfaces[-1]
            surface.point_ids.append(attrs.get("id"))
            surface.point_lines.append(line)
            self._buffer = []
        elif local == "F" and self.stack[-4:] == ["Surface", "Definition", "Faces", "F"]:
            surface = self.surfaces[-1]
            surface.face_hidden.append(attrs.get("i", "0").strip() == "1")
            surface.face_lines.append(line)
            self._buffer = []

    def _text(self, data: str) -> None:
        if self._buffer is not None:
            self._buffer.append(data)

    def _end(self, name: str) -> None:
        local = self.stack.pop()
        if self._buffer is not None and local in ("P", "F"):
            text = "".join(self._buffer)
            self._buffer = None
            if local == "P":
                self.surfaces[-1].point_text.append(text)
            else:
                self.surfaces[-1].face_text.append(text)

    def read(self, path: Path) -> None:
        try:
            with open(path, "rb") as stream:
                self.parser.ParseFile(stream)
        except expat.ExpatError as exc:
            raise LandXmlError(f"not well-formed XML: {expat.ErrorString(exc.code)}", self.file, exc.lineno,
                               exc.offset + 1, tuple(self.stack)) from None
        if self.root is None:
            raise LandXmlError("the file holds no XML element", self.file, 1)


def _scale(reader: _Reader) -> float:
    if reader.units is None:
        return 1.0
    system, unit, line = reader.units
    if unit not in LINEAR_UNITS:
        close = difflib.get_close_matches(unit, LINEAR_UNITS, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else f" (known: {', '.join(LINEAR_UNITS)})"
        raise LandXmlError(f"unknown linearUnit {unit!r} of <{system}>{hint}", reader.file, line, 1,
                           ("LandXML", "Units", system))
    return LINEAR_UNITS[unit]


def _select(reader: _Reader, wanted: str | None) -> _SurfaceText:
    names = [s.name for s in reader.surfaces]
    where = ("LandXML", "Surfaces")
    if not names:
        raise LandXmlError("the file holds no <Surface> (in <Surfaces>)", reader.file, reader.surfaces_line, 1,
                           where)
    if wanted is None:
        if len(names) > 1:
            raise LandXmlError(f"the file holds {len(names)} surfaces ({', '.join(map(repr, names))}); name the one "
                               f"to read (surface:)", reader.file, reader.surfaces[1].line, reader.surfaces[1].column,
                               where + ("Surface",), "surface")
        return reader.surfaces[0]
    for surface in reader.surfaces:
        if surface.name == wanted:
            return surface
    close = difflib.get_close_matches(wanted, names, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise LandXmlError(f"no surface named {wanted!r} (the file's surfaces: {', '.join(map(repr, names))}){hint}",
                       reader.file, reader.surfaces_line, 1, where, "surface")


def _numbers(texts: list[str], lines: list[int], count: int, dtype: Any, what: str, reader: _Reader,
             element: tuple[str, ...]) -> np.ndarray:
    """``texts`` as an ``(n, count)`` array; the first one that is not ``count`` numbers of ``dtype`` is located."""
    tokens = [t.split() for t in texts]
    lengths = np.fromiter(map(len, tokens), dtype=np.int64, count=len(tokens))
    wrong = np.flatnonzero(lengths != count)
    if wrong.size:
        i = int(wrong[0])
        raise LandXmlError(f"{what} is {count} numbers, got {texts[i].strip()!r}", reader.file, lines[i], 1, element)
    flat = [token for row in tokens for token in row]
    try:
        values = np.array(flat, dtype=dtype).reshape(-1, count)
    except (ValueError, OverflowError):
        for i, row in enumerate(tokens):  # only to find which one: the array above is the normal path
            try:
                np.array(row, dtype=dtype)
            except (ValueError, OverflowError):
                kind = ("an integer" if count == 1 else f"{count} integers") if dtype is np.int64 \
                    else ("a number" if count == 1 else f"{count} numbers")
                raise LandXmlError(f"{what} is {kind}, got {texts[i].strip()!r}", reader.file, lines[i], 1,
                                   element) from None
        raise
    if dtype is not np.int64:
        bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
        if bad.size:
            i = int(bad[0])
            raise LandXmlError(f"{what} has a value that is not a finite number: {texts[i].strip()!r}", reader.file,
                               lines[i], 1, element)
    return values


def _surface(reader: _Reader, text: _SurfaceText, scale: float) -> TinSurface:
    file = reader.file
    element = ("LandXML", "Surfaces", "Surface")
    if text.definition_line == 0:
        raise LandXmlError(f"surface {text.name!r} has no <Definition>", file, text.line, text.column, element)
    definition = element + ("Definition",)
    if (text.surf_type or "TIN").upper() != "TIN":
        raise LandXmlError(f"surface {text.name!r} is a {text.surf_type!r} surface; only TIN surfaces "
                           f"(surfType=\"TIN\", points and triangular faces) are read", file, text.definition_line,
                           1, definition)
    if not text.face_text:
        raise LandXmlError(f"surface {text.name!r} has no faces (<Faces><F>); a TIN is read with its triangles",
                           file, text.definition_line, 1, definition)
    p_element, f_element = definition + ("Pnts", "P"), definition + ("Faces", "F")
    neh = _numbers(text.point_text, text.point_lines, 3, np.float64, "a point (northing easting elevation)", reader,
                   p_element)
    ids_text = [str(i + 1) if v is None else v for i, v in enumerate(text.point_ids)]
    ids = _numbers(ids_text, text.point_lines, 1, np.int64, "a point's id", reader, p_element)[:, 0]
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(np.diff(ids[order]) == 0)
    if dup.size:
        i = int(order[dup[0] + 1])
        raise LandXmlError(f"point id {ids[i]} is given twice (first on line {text.point_lines[int(order[dup[0]])]})",
                           file, text.point_lines[i], 1, p_element)
    corners = _numbers(text.face_text, text.face_lines, 3, np.int64, "a face (three point ids)", reader, f_element)
    sorted_ids = ids[order]
    at = np.clip(np.searchsorted(sorted_ids, corners), 0, len(ids) - 1)
    unknown = np.flatnonzero((sorted_ids[at] != corners).any(axis=1))
    if unknown.size:
        i = int(unknown[0])
        missing = int(corners[i][sorted_ids[at[i]] != corners[i]][0])
        raise LandXmlError(f"a face names point {missing}, which the surface's <Pnts> does not have", file,
                           text.face_lines[i], 1, f_element)
    faces = order[at]
    repeated = np.flatnonzero((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2]))
    if repeated.size:
        i = int(repeated[0])
        raise LandXmlError(f"a face names one point twice ({text.face_text[i].strip()!r})", file, text.face_lines[i],
                           1, f_element)
    points = np.column_stack([neh[:, 1], neh[:, 0], neh[:, 2]]) * scale  # file: N E Z -> E N Z
    visible = faces[~np.asarray(text.face_hidden, dtype=bool)]
    if not len(visible):
        raise LandXmlError(f"surface {text.name!r} has no visible faces (all {len(faces)} are <F i=\"1\">)", file,
                           text.definition_line, 1, definition)
    # a face on one line has no area (and would break the triangle finder): dropped
    a, b, c = (points[visible[:, k], :2] for k in range(3))
    u, v = b - a, c - a
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    size = np.maximum((u**2).sum(axis=1), (v**2).sum(axis=1))
    visible = visible[np.abs(cross) > 1e-12 * size]
    if not len(visible):
        raise LandXmlError(f"surface {text.name!r} has no faces with an area (every visible face's corners lie on "
                           f"one line)", file, text.definition_line, 1, definition)
    epsg = None
    if reader.epsg is not None:
        code, line = reader.epsg
        if not code.strip().isdigit():
            raise LandXmlError(f"<CoordinateSystem epsgCode={code!r}> is not an EPSG code (digits)", file, line, 1,
                               ("LandXML", "CoordinateSystem"))
        epsg = int(code)
    return TinSurface(text.name, points, visible, ids, file, text.line, epsg)


def read_landxml(path: str | Path, surface: str | None = None) -> TinSurface:
    """The TIN surface ``surface`` of a LandXML file (the only one when None), in metres; :class:`LandXmlError`
    locates any mistake."""
    path = Path(path)
    file = str(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise LandXmlError(f"cannot read the file: {exc.strerror or exc}", file, 1) from None
    if size > MAX_FILE_BYTES:
        raise LandXmlError(f"the file is {size / 2**20:.0f} MiB; at most {MAX_FILE_BYTES >> 20} MiB is read", file, 1)
    reader = _Reader(file, surface)
    reader.read(path)
    chosen = _select(reader, surface)
    return _surface(reader, chosen, _scale(reader))


def surface_names(path: str | Path) -> list[str]:
    """The names of the surfaces a LandXML file holds, in order (their points are not read)."""
    reader = _Reader(str(path), "\0never a name")
    reader.read(Path(path))
    return [s.name for s in reader.surfaces]


# ----------------------------------------------------------------------------- evaluating


class TinHeights:
    """Heights of a TIN at grid points, linear on each face, NaN off the surface; vectorised, numpy alone.

    The faces are bucketed once on a uniform grid of cells about a face's size (each face listed in every cell its
    bounding box touches); a query finds its cell's candidate faces, tests them all at once with barycentric
    coordinates and interpolates on the first that holds it (on an edge two faces do, with the same height). The
    file's own faces are used — a TIN is the surveyor's triangles, not a Delaunay triangulation of its points.
    Overlapping faces are not detected (the first in the file's order answers). Coordinates are shifted to the
    points' centre first, so that UTM-sized numbers (5 million metres) keep their sub-millimetre digits.
    """

    #: queries evaluated per block (each expands to its cell's candidate faces)
    BLOCK = 100_000
    #: bucket cells, in a face's median bounding-box size (smaller: more cells a face, fewer candidates a query)
    CELL = 0.5

    def __init__(self, surface: TinSurface):
        self.surface = surface
        points = surface.points
        used = points[np.unique(surface.faces)]
        self.offset = used[:, :2].mean(axis=0)
        self.bounds = (used[:, 0].min(), used[:, 0].max(), used[:, 1].min(), used[:, 1].max())
        corners = points[surface.faces][:, :, :2] - self.offset  # (m, 3, 2)
        heights = points[surface.faces][:, :, 2]  # (m, 3)
        self._a = corners[:, 0]
        self._e1, self._e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        self._det = self._e1[:, 0] * self._e2[:, 1] - self._e1[:, 1] * self._e2[:, 0]
        self._z = heights
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        self._origin = lo.min(axis=0)
        extent = hi.max(axis=0) - self._origin
        m = len(corners)
        cell = max(self.CELL * float(np.median((hi - lo).max(axis=1))),
                   float(np.sqrt(extent[0] * extent[1] / (4.0 * m))), 1e-9)
        while True:  # slivers across the whole surface would list each in many cells: coarser until they do not
            shape = (np.floor(extent / cell).astype(np.int64) + 1)
            i0 = np.floor((lo - self._origin) / cell).astype(np.int64)
            i1 = np.minimum(np.floor((hi - self._origin) / cell).astype(np.int64), shape - 1)
            span = i1 - i0 + 1
            counts = span[:, 0] * span[:, 1]
            if counts.sum() <= 16 * m + 100_000:
                break
            cell *= 2.0
        self._cell, self._shape = cell, shape
        face = np.repeat(np.arange(m), counts)
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        width = span[face, 0]
        key = (i0[face, 1] + within // width) * shape[0] + i0[face, 0] + within % width
        order = np.argsort(key, kind="stable")  # within a cell, faces in the file's order
        self._faces = face[order]
        self._starts = np.searchsorted(key[order], np.arange(shape[0] * shape[1] + 1))

    def __call__(self, easting: ArrayLike, northing: ArrayLike) -> FloatArray:
        """Heights at grid points (arrays broadcast), NaN where the surface does not reach."""
        e, n = np.broadcast_arrays(np.asarray(easting, dtype=float), np.asarray(northing, dtype=float))
        xy = np.column_stack([e.ravel() - self.offset[0], n.ravel() - self.offset[1]])
        out = np.full(len(xy), np.nan)
        for block in range(0, len(xy), self.BLOCK):
            out[block:block + self.BLOCK] = self._block(xy[block:block + self.BLOCK])
        return out.reshape(e.shape)

    def _block(self, xy: FloatArray) -> FloatArray:
        out = np.full(len(xy), np.nan)
        with np.errstate(invalid="ignore"):
            index = np.floor((xy - self._origin) / self._cell)
        ok = np.isfinite(index).all(axis=1) & (index >= 0).all(axis=1) & (index < self._shape).all(axis=1)
        queries = np.flatnonzero(ok)
        key = index[ok, 1].astype(np.int64) * self._shape[0] + index[ok, 0].astype(np.int64)
        first, count = self._starts[key], self._starts[key + 1] - self._starts[key]
        query = np.repeat(queries, count)
        slot = np.repeat(first - (np.cumsum(count) - count), count) + np.arange(count.sum())
        face = self._faces[slot]
        d = xy[query] - self._a[face]
        det = self._det[face]
        with np.errstate(divide="ignore", invalid="ignore"):  # a face made in code may have no area: never inside
            u = (d[:, 0] * self._e2[face, 1] - d[:, 1] * self._e2[face, 0]) / det
            v = (self._e1[face, 0] * d[:, 1] - self._e1[face, 1] * d[:, 0]) / det
        eps = 1e-9
        inside = (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps)
        query, face, u, v = query[inside], face[inside], u[inside], v[inside]
        # the first candidate that holds each query (candidates are in cell order, so the file's order)
        hit, first_hit = np.unique(query, return_index=True)
        z = self._z[face[first_hit]]
        u, v = u[first_hit], v[first_hit]
        out[hit] = z[:, 0] + u * (z[:, 1] - z[:, 0]) + v * (z[:, 2] - z[:, 0])
        return out


# ----------------------------------------------------------------------------- writing


def quoteattr(text: str) -> str:
    """``text`` as a double-quoted XML attribute value (xml.sax.saxutils' import costs 20 ms at start-up)."""
    return '"' + (text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")
                  .replace("\n", "&#10;").replace("\t", "&#9;")) + '"'


def _number(value: float, digits: int) -> str:
    text = f"{value:.{digits}f}"
    return "0." + "0" * digits if text == "-0." + "0" * digits else text


def write_landxml(path: str | Path, surfaces: Iterable[TinSurface], *, unit: str = "meter", epsg: int | None = None,
                  crs_name: str = "", digits: int = 4, date: str = "2026-01-01",
                  description: str = "") -> None:
    """Write TIN surfaces (in metres) as a LandXML 1.2 file in ``unit``, points as "northing easting elevation"
    with ``digits`` decimals; the same surfaces give the same text (``date`` is the file's date attribute)."""
    if unit not in LINEAR_UNITS:
        raise ValueError(f"unknown unit {unit!r} (known: {', '.join(LINEAR_UNITS)})")
    factor = LINEAR_UNITS[unit]
    imperial = unit in ("foot", "USSurveyFoot", "inch")
    units = (f'<Imperial linearUnit="{unit}" areaUnit="squareFoot" volumeUnit="cubicYard" temperatureUnit="fahrenheit" '
             f'pressureUnit="inHG" angularUnit="decimal degrees" directionUnit="decimal degrees"/>' if imperial else
             f'<Metric linearUnit="{unit}" areaUnit="squareMeter" volumeUnit="cubicMeter" temperatureUnit="celsius" '
             f'pressureUnit="milliBars" angularUnit="decimal degrees" directionUnit="decimal degrees"/>')
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<LandXML xmlns="{NAMESPACE}" version="1.2" date="{date}" time="00:00:00">',
             f"  <Units>{units}</Units>"]
    if epsg is not None or crs_name:
        attrs = (f" name={quoteattr(crs_name)}" if crs_name else "") + (f' epsgCode="{epsg}"' if epsg is not None else "")
        lines.append(f"  <CoordinateSystem{attrs}/>")
    lines.append('  <Application name="earthcut" manufacturer="earthcut" version="1"/>')
    lines.append("  <Surfaces>")
    for surface in surfaces:
        desc = f" desc={quoteattr(description)}" if description else ""
        lines.append(f"    <Surface name={quoteattr(surface.name)}{desc}>")
        lines.append('      <Definition surfType="TIN">')
        lines.append("        <Pnts>")
        scaled = surface.points / factor
        ids = surface.ids if surface.ids is not None else np.arange(1, len(scaled) + 1)
        for pid, (e, n, z) in zip(ids, scaled):
            lines.append(f'<P id="{int(pid)}">{_number(n, digits)} {_number(e, digits)} '
                         f"{_number(z, digits)}</P>")
        lines.append("        </Pnts>")
        lines.append("        <Faces>")
        for a, b, c in ids[surface.faces]:
            lines.append(f"<F>{int(a)} {int(b)} {int(c)}</F>")
        lines.append("        </Faces>")
        lines.append("      </Definition>")
        lines.append("    </Surface>")
    lines.append("  </Surfaces>")
    lines.append("</LandXML>")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def grid_tin(name: str, xs: ArrayLike, ys: ArrayLike, z: ArrayLike) -> TinSurface:
    """A TIN over a rectilinear grid of nodes ``xs`` x ``ys`` with heights ``z[iy, ix]``, two faces a cell (in the
    coordinates given: the caller transforms them to grid coordinates first if need be)."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    z = np.asarray(z, dtype=float).reshape(len(ys), len(xs))
    xx, yy = np.meshgrid(xs, ys)
    index = np.arange(xx.size).reshape(xx.shape)
    a, b = index[:-1, :-1].ravel(), index[:-1, 1:].ravel()
    c, d = index[1:, 1:].ravel(), index[1:, :-1].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return TinSurface(name, np.column_stack([xx.ravel(), yy.ravel(), z.ravel()]), faces)


__all__ = ["LINEAR_UNITS", "LandXmlError", "TinHeights", "TinSurface", "grid_tin", "read_landxml", "surface_names",
           "write_landxml"]

"""Where a mission's tree is written: its own ``tree:`` section, or the XML file it names (``tree: {file:}``)."""

from __future__ import annotations

from pathlib import Path

from earthcut.model.yamlfile import ConfigError, LocatedData


def tree_file(located: LocatedData) -> Path | None:
    """The XML file the mission ``located`` holds names as its tree (relative to the mission file), if any."""
    section = located.data.get("tree") if isinstance(located.data, dict) else None
    name = section.get("file") if isinstance(section, dict) else None
    return None if name is None else Path(located.file).parent / str(name)


def tree_source(located: LocatedData) -> LocatedData:
    """The located tree document (``{tree: {root:, subtrees:}}``) of the mission ``located`` holds.

    An XML file is read relative to the mission file; its mistakes are located in it, and a
    file that cannot be read at the mission's ``tree.file``.
    """
    path = tree_file(located)
    if path is None:
        return located
    if not path.is_file():
        raise ConfigError([located.locate(("tree", "file"), message=f"tree file not found: {path}")])
    from .xml_read import xml_tree_source  # noqa: PLC0415 - the XML reader only for a mission that names a file
    from .xml_source import read_xml  # noqa: PLC0415

    return xml_tree_source(read_xml(path), str(path))

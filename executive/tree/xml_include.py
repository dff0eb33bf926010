"""The <BehaviorTree> elements of an XML tree file and of the files it includes, every mistake located.

BehaviorTree.CPP v4 reads ``<include path="subtrees/drive.xml"/>``, a direct child of ``<root>``,
the path relative to the including file; py_trees' parser (``_inline_imports_into_root``) reads
``<Import src=...>`` and ``<Include file=...>``, tag case-insensitive, top level only. Read here:

* the tag ``include`` or ``import`` (any case), only as a direct child of ``<root>``; the file is
  its ``path``, ``file`` or ``src`` attribute, relative to the including file (or absolute);
* the included file's ``<BehaviorTree>`` elements are known to every ``<SubTree ID>`` as if
  written in the including file; its own includes are read relative to itself; its
  ``main_tree_to_execute`` is not read (the main tree is the including file's);
* a file included again (not on the chain that includes it) adds nothing the second time, as in
  py_trees; one that includes itself, directly or through others, is a cycle and refused;
* a ``<BehaviorTree ID>`` defined twice, in one file or in any two, is refused.

A missing, unreadable or malformed included file, an include without a path, an include that is
not a direct child of ``<root>``, a cycle and an included file whose root is not ``<root>`` are
each located at the include element (the file's own ``FILE:LINE:COL`` named in the message where
it has one); a mistake inside an included file is located in that file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from earthcut.model.yamlfile import ConfigError, Located

from .xml_source import Position, XmlElement, read_xml

#: tags of an include (lower case; the tag is read in any case)
INCLUDE_TAGS = ("include", "import")
#: attributes that name the included file, in the order looked up (BehaviorTree.CPP's, then py_trees')
PATH_ATTRIBUTES = ("path", "file", "src")
#: top-level elements other than <BehaviorTree> and includes that are read past
SKIPPED = ("TreeNodesModel",)
#: deepest chain of includes read (a file including a file including ...)
MAX_INCLUDE_DEPTH = 32


def is_include(element: XmlElement) -> bool:
    return element.tag.lower() in INCLUDE_TAGS


@dataclass
class TreeFiles:
    """Every <BehaviorTree> by ID (the including file's and its includes'), and the main file's own IDs."""

    trees: dict[str, XmlElement] = field(default_factory=dict)
    own: list[str] = field(default_factory=list)
    errors: list[Located] = field(default_factory=list)


class _Collector:
    def __init__(self) -> None:
        self.out = TreeFiles()
        self.included: set[Path] = set()

    def error(self, position: Position, file: str, message: str) -> None:
        self.out.errors.append(Located(getattr(position, "file", file), position[0], position[1], (), message))

    def file(self, root: XmlElement, file: str, chain: tuple[tuple[Path, str], ...]) -> list[str]:
        """Index the <BehaviorTree>s of ``root`` (of ``file``) and read its includes; the IDs it defines."""
        own = []
        for element in root.children:
            if element.tag == "BehaviorTree":
                tree_id = self.index(element)
                if tree_id is not None:
                    own.append(tree_id)
            elif is_include(element):
                self.include(element, file, chain)
            elif element.tag not in SKIPPED:
                self.error(element.position, file, f"unexpected <{element.tag}> in <root>: it holds <BehaviorTree> "
                                                   f"elements (and <include>s, a <TreeNodesModel>)")
            if element.tag not in SKIPPED:
                self.nested(element, file)
        return own

    def index(self, element: XmlElement) -> str | None:
        tree_id = element.attrib.get("ID")
        if not tree_id:
            self.error(element.position, element.file, "a <BehaviorTree> needs an ID")
            return None
        first = self.out.trees.get(tree_id)
        if first is not None:
            self.error(element.attr_position("ID"), element.file,
                       f"two <BehaviorTree> elements have the ID {tree_id!r} (the first at {first.where})")
            return None
        self.out.trees[tree_id] = element
        return tree_id

    def nested(self, element: XmlElement, file: str) -> None:
        """An include below a top-level element is not read: refuse it rather than take it for a node."""
        stack = list(element.children)
        while stack:
            inner = stack.pop()
            if is_include(inner):
                self.error(inner.position, file, f"<{inner.tag}> is read only as a direct child of <root> (as "
                                                 f"BehaviorTree.CPP and py_trees read it), not inside "
                                                 f"<{element.tag}>")
            stack.extend(inner.children)

    def include(self, element: XmlElement, file: str, chain: tuple[tuple[Path, str], ...]) -> None:
        tag, position = element.tag, element.position
        if "ros_pkg" in element.attrib:
            self.error(element.attr_position("ros_pkg"), file, f"<{tag} ros_pkg=...> is not read: give the file's "
                                                               f"path relative to this one")
            return
        names = [a for a in PATH_ATTRIBUTES if a in element.attrib]
        name = element.attrib[names[0]].strip() if names else ""
        if not name:
            self.error(position, file, f"an <{tag}> names the file it includes: path=\"...\" (relative to this "
                                       f"file; file= and src= are read too)")
            return
        target = Path(name) if Path(name).is_absolute() else Path(file).parent / name
        try:
            key = target.resolve()
            found = target.is_file()
        except (OSError, ValueError) as exc:  # a name too long, a loop of links, ...
            self.error(position, file, f"cannot include {name}: {exc}")
            return
        for i, (seen, _) in enumerate(chain):
            if seen == key:
                cycle = " -> ".join([shown for _, shown in chain[i:]] + [str(target)])
                self.error(position, file, f"the includes make a cycle ({cycle})")
                return
        if key in self.included:
            return  # already read, from elsewhere: its trees are known once
        if len(chain) > MAX_INCLUDE_DEPTH:
            self.error(position, file, f"includes are nested more than {MAX_INCLUDE_DEPTH} deep")
            return
        if not found:
            self.error(position, file, f"included file not found: {target}")
            return
        shown = Path(os.path.normpath(target))  # subtrees/../lib/x.xml as lib/x.xml, where that is the same file
        if shown != target and shown.is_file() and os.path.samefile(shown, target):
            target = shown
        try:
            root = read_xml(target)
        except ConfigError as exc:
            problems = "; ".join(f"{m.file}:{m.line}:{m.column}: {m.message}" for m in exc.messages)
            self.error(position, file, f"cannot include {name}: {problems}")
            return
        if root.tag != "root":
            self.error(position, file, f"cannot include {name}: its root element is <{root.tag}>, not the <root> "
                                       f"of a BehaviorTree.CPP tree file ({root.where})")
            return
        self.included.add(key)
        self.file(root, str(target), chain + ((key, str(target)),))


def tree_files(root: XmlElement, file: str) -> TreeFiles:
    """The <BehaviorTree>s of the tree file ``root`` (a ``<root>``, read from ``file``) and of every file it includes,
    with the located mistakes of its top level and its includes (none raised)."""
    collector = _Collector()
    main = Path(file).resolve()
    collector.included.add(main)
    collector.out.own = collector.file(root, file, ((main, file),))
    return collector.out

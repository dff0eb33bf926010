"""earthcut's own leaf models, kept between runs like Python keeps bytecode.

Reading a leaf's declarations off its class (:meth:`.leaf_model.LeafModel.of`) means
importing it; ``earthcut validate`` would then import every behaviour of the tree and
py_trees with them. So the models of the leaves earthcut itself registers are written
to a JSON file once and read from it after.

The file is keyed, like Python's bytecode cache, by the size and modification time of
every source file of earthcut's ``behaviours``, ``plugins``, ``backends`` and ``model``
(what a leaf's declarations can depend on), and by the entry points themselves: when
any of them changes, the models are read off the classes again and the file rewritten.
A file that cannot be read, parsed or written is not an error; the classes are imported,
as without a cache.

Where: ``$EARTHCUT_CACHE_DIR``, else ``$XDG_CACHE_HOME/earthcut``, else
``~/.cache/earthcut``; ``EARTHCUT_CACHE_DIR=`` (empty) keeps no cache.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import os
import sys
import tempfile
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from .leaf_model import LeafModel

#: bumped when the file's layout or :class:`LeafModel`'s fields change
FORMAT = 1
#: earthcut's packages whose sources the models depend on
SOURCE_PACKAGES = ("earthcut.behaviours", "earthcut.plugins", "earthcut.backends", "earthcut.model")
#: the modules that read a model off a class and keep it: a change to them is a change to every model
_READERS = (sys.modules[LeafModel.__module__].__file__ or "", __file__)
#: the environment variable naming the cache folder (empty: no cache)
CACHE_DIR_VARIABLE = "EARTHCUT_CACHE_DIR"


def cache_dir(environ: os._Environ[str] | dict[str, str] = os.environ) -> Path | None:
    """The folder the cache lives in, or None where ``EARTHCUT_CACHE_DIR`` is set empty."""
    given = environ.get(CACHE_DIR_VARIABLE)
    if given is not None:
        return Path(given) if given else None
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "earthcut"


def source_signature(entries: Iterable[tuple[str, str]]) -> str:
    """What the models depend on, as text: the leaves' entry points (name, ``module:attribute``), the Python
    version and the size and modification time of each source file of :data:`SOURCE_PACKAGES`.

    Kept whole in the file and compared exactly: no digest to collide."""
    lines = [f"format {FORMAT}", f"python {sys.version}"]
    lines += [f"entry {name} {source}" for name, source in sorted(entries)]
    for package in SOURCE_PACKAGES:
        for root in _package_roots(package):
            lines += [f"{package} {path} {stat.st_size} {stat.st_mtime_ns}" for path, stat in _sources(root)]
    for reader in _READERS:  # how a model is read off a class, and this file's own layout
        stat = os.stat(reader)
        lines.append(f"reader {os.path.basename(reader)} {stat.st_size} {stat.st_mtime_ns}")
    return "\n".join(lines)


@functools.lru_cache(maxsize=None)
def _package_roots(package: str) -> tuple[str, ...]:
    spec = importlib.util.find_spec(package)
    return tuple(spec.submodule_search_locations or ()) if spec is not None else ()


def _sources(root: str) -> list[tuple[str, os.stat_result]]:
    """(path relative to ``root``, its stat) for every ``.py`` file below ``root``, in a fixed order."""
    found = []
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                found.append((os.path.relpath(path, root), os.stat(path)))
    return found


class LeafModelCache:
    """The cached models of the leaves in ``entries`` (name -> ``module:attribute``), for one source signature.

    :meth:`get` answers from the file; on the first miss the models of every entry are read
    off their classes (``load(name)`` imports one) and the file is written.
    """

    def __init__(self, entries: dict[str, str], load: Callable[[str], LeafModel],
                 folder: Path | None = None, signature: str | None = None):
        self.entries = entries
        self._load = load
        self.folder = folder if folder is not None else cache_dir()
        self._signature = signature
        self._models: dict[str, LeafModel] | None = None

    @property
    def signature(self) -> str:
        if self._signature is None:
            self._signature = source_signature(self.entries.items())
        return self._signature

    @property
    def path(self) -> Path | None:
        """The cache file: one per installed copy of earthcut (named after where its sources are), holding the
        models of one source signature."""
        if self.folder is None:
            return None
        where = "\n".join(root for package in SOURCE_PACKAGES for root in _package_roots(package))
        return self.folder / f"leaf-models-{zlib.crc32(where.encode()):08x}.json"

    def get(self, name: str) -> LeafModel | None:
        """The model of leaf ``name``; None where it is not one of ``entries`` or cannot be had from the cache
        (its class fails to load, or there is no cache folder): the caller reads the class itself."""
        if name not in self.entries or self.folder is None:
            return None
        if self._models is None:
            self._models = self._read()
        if self._models is None:
            self._models = self._fill()
            self._write(self._models)
        return self._models.get(name)

    def _read(self) -> dict[str, LeafModel] | None:
        path = self.path
        try:
            data = json.loads(path.read_text(encoding="utf-8")) if path is not None else None
            if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("signature") != self.signature:
                return None
            return {name: LeafModel.from_json(model) for name, model in data["leaves"].items()
                    if self.entries.get(name) == model.pop("source", None)}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):  # missing, unreadable or not ours
            return None

    def _fill(self) -> dict[str, LeafModel]:
        models = {}
        for name in self.entries:
            try:
                models[name] = self._load(name)
            except Exception:  # noqa: BLE001 - a leaf that fails to load is not cached; asked for, it says why
                continue
        return models

    def _write(self, models: dict[str, LeafModel]) -> None:
        path = self.path
        if path is None:
            return
        document: dict[str, Any] = {
            "format": FORMAT, "signature": self.signature,
            "leaves": {name: {"source": self.entries[name], **model.to_json()} for name, model in models.items()}}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        except OSError:  # a read-only or missing home: no cache, nothing else changes
            return
        try:
            with os.fdopen(handle, "w", encoding="utf-8") as out:
                json.dump(document, out, indent=1, sort_keys=True)
            os.replace(temporary, path)  # whole or not at all, for runs side by side
        except OSError:
            with contextlib.suppress(OSError):
                os.unlink(temporary)


__all__ = ["CACHE_DIR_VARIABLE", "LeafModelCache", "cache_dir", "source_signature"]

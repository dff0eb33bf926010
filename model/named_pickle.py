"""Pickling with named references: objects the reader builds again are saved by name, not copied.

A checkpoint saves state that points at objects a resumed run makes afresh from its
mission — the backend, the machine model, the plugins. Copying those would be wrong (a
PyBullet client cannot be copied; a machine model would be duplicated), so they are given
names: the pickle holds the name where the object was, and loading binds each name to the
reader's object of that name (pickle's persistent ids).
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Mapping
from typing import Any


class UnknownName(KeyError):
    """The data refers to a named object the reader did not give."""


class _Pickler(pickle.Pickler):
    def __init__(self, file: io.BytesIO, names: dict[int, str]):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.names = names

    def persistent_id(self, obj: Any) -> str | None:
        return self.names.get(id(obj))


class _Unpickler(pickle.Unpickler):
    def __init__(self, file: io.BytesIO, shared: Mapping[str, Any]):
        super().__init__(file)
        self.shared = shared

    def persistent_load(self, pid: str) -> Any:
        if pid not in self.shared:
            raise UnknownName(pid)
        return self.shared[pid]


def dumps(obj: Any, shared: Mapping[str, Any]) -> bytes:
    """``obj`` pickled, each object of ``shared`` (by identity) saved as its name."""
    buffer = io.BytesIO()
    _Pickler(buffer, {id(value): name for name, value in shared.items()}).dump(obj)
    return buffer.getvalue()


def loads(data: bytes, shared: Mapping[str, Any]) -> Any:
    """What :func:`dumps` saved, each name bound to ``shared``'s object (:class:`UnknownName` if it has none)."""
    return _Unpickler(io.BytesIO(data), shared).load()

"""A small LRU of values keyed by the identity of the objects they were computed from, which it does
not keep alive (weak references): an entry goes when one of its objects does, so a cache of a layer's
derived arrays never holds a finished plan's layers."""

from __future__ import annotations

import math
import threading
import weakref
from collections import OrderedDict
from collections.abc import Callable
from typing import Any


class IdentityLRU:
    """At most ``size`` entries and ``max_bytes`` of values (``nbytes(value)``; the newest is always
    kept), each found again only while all of its objects are alive and the same."""

    def __init__(self, size: int, max_bytes: float = math.inf, nbytes: Callable[[Any], int] = lambda value: 0) -> None:
        self._entries: OrderedDict[tuple, tuple[tuple[weakref.ref, ...], Any]] = OrderedDict()
        self._size, self._max_bytes, self._nbytes = size, max_bytes, nbytes
        self._lock = threading.Lock()

    def get(self, objects: tuple, extra: tuple = ()) -> Any:
        """The value kept for ``objects`` (weak-referenceable) and the hashable ``extra``, else None."""
        key = (*map(id, objects), *extra)
        with self._lock:
            entry = self._entries.get(key)
            if entry is None or any(ref() is not obj for ref, obj in zip(entry[0], objects, strict=True)):
                return None
            self._entries.move_to_end(key)
            return entry[1]

    def put(self, objects: tuple, value: Any, extra: tuple = ()) -> Any:
        """Keep ``value`` for ``objects`` and ``extra`` (the entries of objects gone are dropped); returns it."""
        key = (*map(id, objects), *extra)
        with self._lock:
            for k in [k for k, (refs, _) in self._entries.items() if any(ref() is None for ref in refs)]:
                del self._entries[k]
            self._entries[key] = (tuple(weakref.ref(obj) for obj in objects), value)
            self._entries.move_to_end(key)
            while len(self._entries) > 1 and (
                len(self._entries) > self._size
                or sum(self._nbytes(v) for _, v in self._entries.values()) > self._max_bytes
            ):
                self._entries.popitem(last=False)
        return value

    def pop(self, objects: tuple, extra: tuple = ()) -> Any:
        """:meth:`get`, the entry then forgotten."""
        value = self.get(objects, extra)
        if value is not None:
            with self._lock:
                self._entries.pop((*map(id, objects), *extra), None)
        return value

"""The vector env's info dict, whose arrays are built on first access.

gymnasium's vector format is a ``dict`` of arrays with one entry per env and a boolean
``_key`` mask beside each key. Building all of them every step cost the vector env about a third
of its step time at N = 1024, while most callers read a few keys or none. :class:`BatchInfo` is
that ``dict``: it takes one snapshot of the kernel's outputs when the step returns (so its values
never change afterwards, whatever the env does next), and builds an entry from the snapshot when
it is first read. Iterating over it, comparing, printing, copying or pickling it builds every
entry first, so from then on it is an ordinary ``dict`` in every respect; ``isinstance(info,
dict)`` holds throughout, as gymnasium's wrappers require.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

#: Builds the value of an entry from its recipe (called at most once per key).
Maker = Callable[[Any], Any]


class BatchInfo(dict):
    """A ``dict`` whose entries are computed when first read.

    Args:
        recipes: key -> recipe of every entry, in the order iteration yields them. It is read,
            never written: the dict copies it when it first builds, sets or deletes an entry
            (a step's info that is never read, the usual case, copies nothing; the copy took
            about 1 us of every step at N = 1024).
        make: turns a recipe into the entry's value.
    """

    __slots__ = ("_builders", "_make", "_order")

    def __init__(self, recipes: dict[str, Any], make: Maker) -> None:
        super().__init__()
        #: The recipes of the entries not built yet: ``recipes`` itself until the first change.
        self._builders = recipes
        self._make = make
        self._order = recipes

    def _own_builders(self) -> dict[str, Any]:
        """The pending recipes as this dict's own copy, made on the first change."""
        if self._builders is self._order:
            self._builders = dict(self._order)
        return self._builders

    # --- building ---------------------------------------------------------------------------
    def _build(self, key: Any) -> Any:
        value = self._make(self._own_builders().pop(key))
        dict.__setitem__(self, key, value)
        return value

    def _build_all(self) -> None:
        """Build every pending entry and restore the documented key order."""
        if not self._builders:
            return
        for key in list(self._builders):
            self._build(key)
        entries = dict(dict.items(self))
        dict.clear(self)
        for key in self._order:
            if key in entries:
                dict.__setitem__(self, key, entries.pop(key))
        dict.update(self, entries)

    # --- reading one entry ------------------------------------------------------------------
    def __getitem__(self, key: Any) -> Any:
        if key in self._builders:
            return self._build(key)
        return dict.__getitem__(self, key)

    def get(self, key: Any, default: Any = None) -> Any:
        if key in self._builders:
            return self._build(key)
        return dict.get(self, key, default)

    def __contains__(self, key: Any) -> bool:
        return key in self._builders or dict.__contains__(self, key)

    def __len__(self) -> int:
        return dict.__len__(self) + len(self._builders)

    # --- writing ----------------------------------------------------------------------------
    def __setitem__(self, key: Any, value: Any) -> None:
        if key in self._builders:
            self._own_builders().pop(key)
        dict.__setitem__(self, key, value)

    def __delitem__(self, key: Any) -> None:
        if key in self._builders:
            self._own_builders().pop(key)
        else:
            dict.__delitem__(self, key)

    def pop(self, key: Any, *default: Any) -> Any:
        if key in self._builders:
            self._build(key)
        return dict.pop(self, key, *default)

    def setdefault(self, key: Any, default: Any = None) -> Any:
        if key in self._builders:
            return self._build(key)
        return dict.setdefault(self, key, default)

    def update(self, *args: Any, **kwargs: Any) -> None:
        for key, value in dict(*args, **kwargs).items():
            self[key] = value

    def clear(self) -> None:
        self._builders = {}
        dict.clear(self)

    def popitem(self) -> tuple[Any, Any]:
        self._build_all()
        return dict.popitem(self)

    def __ior__(self, other: Any) -> BatchInfo:
        self.update(other)
        return self

    # --- everything at once -----------------------------------------------------------------
    def __iter__(self) -> Iterator[Any]:
        self._build_all()
        return dict.__iter__(self)

    def __reversed__(self) -> Iterator[Any]:
        self._build_all()
        return dict.__reversed__(self)

    def keys(self):  # type: ignore[override]
        self._build_all()
        return dict.keys(self)

    def values(self):  # type: ignore[override]
        self._build_all()
        return dict.values(self)

    def items(self):  # type: ignore[override]
        self._build_all()
        return dict.items(self)

    def copy(self) -> dict[str, Any]:  # type: ignore[override]
        """A plain ``dict`` with every entry built."""
        self._build_all()
        return dict(dict.items(self))

    def __eq__(self, other: object) -> bool:
        self._build_all()
        if isinstance(other, BatchInfo):
            other._build_all()
        return dict.__eq__(self, other)

    def __ne__(self, other: object) -> bool:
        return not self == other

    __hash__ = None  # type: ignore[assignment]

    def __or__(self, other: Any) -> dict[str, Any]:
        merged = self.copy()
        merged.update(other)
        return merged

    def __ror__(self, other: Any) -> dict[str, Any]:
        merged = dict(other)
        merged.update(self.copy())
        return merged

    def __repr__(self) -> str:
        self._build_all()
        return dict.__repr__(self)

    def __reduce__(self) -> tuple[Any, ...]:
        """Copies and pickles are plain dicts (``copy.deepcopy``, subprocess and Ray workers)."""
        return (dict, (self.copy(),))

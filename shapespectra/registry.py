"""Registries: where things that come in kinds (methods, export formats) are declared once.

Each kind is a package with one module per item; the module registers its item when imported,
and :meth:`Registry.discover` imports every public module of the package. Everything else (the
parameter resolution, the command line, the API's schemas and listings, the web page) reads the
registry, so adding a method or a format is one new file.
"""

from __future__ import annotations

import importlib
import pkgutil
import warnings
from collections.abc import Iterator, Mapping
from typing import Generic, Protocol, TypeVar

from .errors import ParameterError


class Named(Protocol):
    name: str
    rank: int


T = TypeVar("T", bound=Named)


class Registry(Mapping[str, T], Generic[T]):
    """Items of one kind by name, iterated in order of their ``rank`` (then name).

    Parameters
    ----------
    kind : what the items are, as a parameter name (``"method"``, ``"format"``): named in errors
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, T] = {}

    def register(self, item: T) -> T:
        """Add ``item`` under ``item.name``; a second item of the same name is an error."""
        if item.name in self._items:
            raise ValueError(f"a {self.kind} named {item.name!r} is registered already")
        self._items[item.name] = item
        return item

    def unregister(self, name: str) -> None:
        """Remove the item ``name`` (for plug-ins that replace one, and for tests)."""
        del self._items[name]

    def lookup(self, name: str) -> T:
        """The item ``name``; raises :class:`ParameterError` naming every registered one."""
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise ParameterError(self.kind, f"must be one of {', '.join(self)}, got {name!r}") from None

    def discover(self, package: str) -> None:
        """Import every public module of ``package`` (each registers its items)."""
        module = importlib.import_module(package)
        for info in pkgutil.iter_modules(module.__path__):
            if not info.name.startswith("_"):
                importlib.import_module(f"{package}.{info.name}")

    def discover_plugins(self, group: str, add) -> list[str]:
        """Load every entry point of ``group`` installed by other packages and ``add`` each item
        it names that is not registered yet (an entry point may name a module that registers its
        items itself when imported). A plug-in that fails to load is skipped with a warning
        naming it: another package's bug must not take the library down. Returns the names
        added."""
        from importlib.metadata import entry_points

        before = set(self._items)
        for entry in entry_points(group=group):
            try:
                loaded = entry.load()
                if isinstance(loaded, type) and getattr(loaded, "name", None) not in self._items:
                    add(loaded)
            except Exception as exc:  # noqa: BLE001 (any failure of a plug-in is its own)
                warnings.warn(
                    f"the {self.kind} plug-in {entry.name!r} ({entry.value}) was not loaded: "
                    f"{type(exc).__name__}: {exc}",
                    stacklevel=2,
                )
        return sorted(set(self._items) - before)

    def __getitem__(self, name: str) -> T:
        return self._items[name]

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._items, key=lambda name: (self._items[name].rank, name)))

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self)})"

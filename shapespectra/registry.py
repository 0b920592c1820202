"""Registries: where things that come in kinds (methods, export formats) are declared once.

Each kind is a package with one module per item; the module registers its item when imported,
and :meth:`Registry.discover` imports every public module of the package. Everything else (the
parameter resolution, the command line, the API's schemas and listings, the web page) reads the
registry, so adding a method or a format is one new file.
"""

from __future__ import annotations

import importlib
import pkgutil
import threading
import warnings
from collections.abc import Callable, Iterator, Mapping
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
        self.plugins: list[str] = []
        """The names the plug-ins added, once they are loaded (:meth:`plugins_from`)."""
        self._plugin_source: tuple[str, Callable] | None = None
        self._plugin_lock = threading.RLock()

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
            return self[name]
        except (KeyError, TypeError):
            raise ParameterError(self.kind, f"must be one of {', '.join(self)}, got {name!r}") from None

    def discover(self, package: str) -> None:
        """Import every public module of ``package`` (each registers its items)."""
        module = importlib.import_module(package)
        for info in pkgutil.iter_modules(module.__path__):
            if not info.name.startswith("_"):
                importlib.import_module(f"{package}.{info.name}")

    def plugins_from(self, group: str, add: Callable[[type], object]) -> None:
        """Take the items of the entry point group ``group`` that other installed packages declare,
        each added by ``add`` unless registered already (an entry point may also name a module
        that registers its items itself when imported).

        They are loaded when first needed: when the items are listed or counted, or when a name is
        not among the registered ones. Finding entry points reads every installed package's
        metadata (a tenth of a second), which a lookup of a built-in item does not wait for.
        """
        self._plugin_source = (group, add)

    def load_plugins(self) -> list[str]:
        """Load the plug-ins of :meth:`plugins_from` now, if not yet; returns the names they added.
        A plug-in that fails to load is skipped with a warning naming it: another package's bug
        must not take the library down."""
        with self._plugin_lock:
            if self._plugin_source is None:
                return self.plugins
            (group, add), self._plugin_source = self._plugin_source, None  # once, even re-entered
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
            self.plugins.extend(sorted(set(self._items) - before))
        return self.plugins

    def __getitem__(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            pass
        self.load_plugins()  # (waits for another thread's loading to finish)
        return self._items[name]

    def __iter__(self) -> Iterator[str]:
        self.load_plugins()
        return iter(sorted(self._items, key=lambda name: (self._items[name].rank, name)))

    def __len__(self) -> int:
        self.load_plugins()
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self)})"

"""The table of mesh formats: one :class:`Format` per format, registered by the format's module."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from ..errors import ParameterError
from ..registry import Registry

if TYPE_CHECKING:
    from ._keeping import Keeper
    from ._reading import Reader
    from ._writing import ExportFormat

ONLY_GEOMETRY = "the file holds only geometry"
"""Why a file with nothing but vertices and faces is not kept: the bare geometry is all of it."""


@dataclass(frozen=True)
class Format:
    """A mesh file format: what of it this library reads, writes and keeps.

    Attributes
    ----------
    name : the format's name and usual file suffix (``"ply"``)
    rank : position in listings, lowest first
    reader : how an upload in it is recognised and read (:class:`~._reading.Reader`), or ``None``
    writer : how a result is written in it, and its encodings (:class:`~._writing.ExportFormat`),
        or ``None``
    keeper : how an upload in it is written back whole, its other contents kept, with filtered
        positions (:class:`~._keeping.Keeper`), or ``None``
    not_kept : why an upload in it is written back as bare geometry, where there is no keeper or
        the keeper declines it
    y_up : its coordinates are Y-up by definition (glTF), so no up axis is guessed
    """

    name: str
    rank: int
    reader: Reader | None = None
    writer: ExportFormat | None = None
    keeper: Keeper | None = None
    not_kept: str = ONLY_GEOMETRY
    y_up: bool = False

    def __post_init__(self) -> None:
        for part in (self.reader, self.writer):
            if part is not None and part.name != self.name:
                raise ValueError(f"the format {self.name!r} has a part named {part.name!r}")


FORMATS: Registry[Format] = Registry("format")
"""Every mesh format by name, in listing order."""

P = TypeVar("P")


class Parts(Mapping[str, P], Generic[P]):
    """The formats that have one part (``"reader"``, ``"writer"`` or ``"keeper"``), that part by
    the format's name, in listing order: a view of :data:`FORMATS`, never a second table.

    Parameters
    ----------
    part : the attribute of :class:`Format` to view
    """

    def __init__(self, part: str):
        self.part = part

    def __getitem__(self, name: str) -> P:
        found: Any = getattr(FORMATS[name], self.part)
        if found is None:
            raise KeyError(name)
        return found

    def __iter__(self) -> Iterator[str]:
        return (name for name in FORMATS if getattr(FORMATS[name], self.part) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def lookup(self, name: str) -> P:
        """The part of the format ``name``; raises :class:`ParameterError` naming every one there is."""
        try:
            return self[name]
        except (KeyError, TypeError):
            raise ParameterError("format", f"must be one of {', '.join(self)}, got {name!r}") from None

    def __repr__(self) -> str:
        return f"Parts({self.part!r}: {', '.join(self)})"

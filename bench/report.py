"""A bench's tables into bench/tables/NAME.md and its headline into its section of
bench/README.md, each between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->``, with the
machine and the commit they were measured on."""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import subprocess
import sys
from collections.abc import Callable, Collection, Iterable, Iterator
from pathlib import Path

from bench import ROOT
from bench.machine import machine, machine_line

README = ROOT / "bench" / "README.md"
TABLES = ROOT / "bench" / "tables"
"""Where each bench's whole output goes, ``NAME.md``: committed, unlike bench/results/."""


def commit() -> str | None:
    """The checkout's short commit hash, or ``None`` outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip()


def write_section(
    name: str, body: str, headline: str | None = None, readme: Path | None = README, tables: Path = TABLES
) -> None:
    """Write ``body`` into bench/tables/NAME.md and ``headline`` into the section ``name`` of
    ``readme``, each with a line naming the machine and the commit (the README's the processor
    and its cores, ending with a link to the whole table). Only the marked part of either file changes; a file or section not there
    yet is made.

    Parameters
    ----------
    name : str
        The section's marker name, ``<!-- bench:name -->``: the bench's module name.
    body : str
        The bench's markdown, its table(s) as it printed them.
    headline : str or None
        The few rows of ``body`` a reader of the README wants first (the ratios to the peer);
        ``None`` where ``body`` is short enough to be its own headline.
    readme, tables : Path
        The README and the folder of whole tables, bench/README.md and bench/tables/ by default;
        ``readme=None`` for a table the README only links to (a bench's second table).
    """
    hash_ = commit()
    where = f"at commit {hash_} on" if hash_ else "on"
    full = tables / f"{name}.md"
    link = Path(os.path.relpath(full, readme.parent)).as_posix()
    _replace(full, name, f"{body.strip()}\n\nMeasured {where} {machine_line()}.")
    if readme is None:
        return
    cpu = machine()  # the README names the processor; the whole table the libraries and solver too
    short = f"Measured {where} {cpu['cpu']}, {cpu['cores']} cores."
    _replace(readme, name, f"{(headline or body).strip()}\n\n{short} In full: [{link}]({link}).")


def _replace(path: Path, name: str, inner: str) -> None:
    """Put ``inner`` between the markers of ``name`` in ``path``, appending them if missing."""
    start, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
    section = f"{start}\n{inner}\n{end}"
    text = path.read_text() if path.exists() else f"# bench: {name}\n"
    before, found, rest = text.partition(start)
    if found and end in rest:
        text = before + section + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + f"\n\n{section}\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def printed(print_table: Callable[..., object], *args: object) -> str:
    """What ``print_table(*args)`` prints, kept from stdout: a headline from a bench's own table."""
    with contextlib.redirect_stdout(io.StringIO()) as out:
        print_table(*args)
    return out.getvalue()


def columns(table: str, keep: Collection[str]) -> str:
    """The markdown ``table`` with only the columns whose heading is in ``keep``, cells unchanged;
    a table without such a heading, and lines outside tables, stay whole."""
    lines, chosen = [], None
    for line in table.splitlines():
        if not line.startswith("|"):
            lines.append(line)
            chosen = None
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if chosen is None:  # a table's heading
            chosen = [i for i, c in enumerate(cells) if c in keep] or list(range(len(cells)))
        kept = [cells[i] for i in chosen if i < len(cells)]
        rule = all(c and set(c) <= set("-:") for c in kept)  # the line under the heading
        lines.append("|" + "|".join(kept) + "|" if rule else "| " + " | ".join(kept) + " |")
    return "\n".join(lines) + "\n"


def worst_per_method(rows: Iterable[dict], key: Callable[[dict], float]) -> list[dict]:
    """Per ``row["method"]``, in the order they first come, the row where ``key`` is largest."""
    worst: dict[str, dict] = {}
    for r in rows:
        if r["method"] not in worst or key(r) > key(worst[r["method"]]):
            worst[r["method"]] = r
    return list(worst.values())


def add_write_flag(parser: argparse.ArgumentParser) -> None:
    """The ``--write`` flag every bench that prints a table takes."""
    parser.add_argument(
        "--write",
        action="store_true",
        help="also write the tables into bench/tables/ and a headline into bench/README.md",
    )


class _Tee(io.StringIO):
    def __init__(self, stream) -> None:
        super().__init__()
        self.stream = stream

    def write(self, text: str) -> int:
        self.stream.write(text)
        return super().write(text)

    def flush(self) -> None:
        self.stream.flush()


@contextlib.contextmanager
def recorded() -> Iterator[io.StringIO]:
    """What the block prints to stdout, printed as ever and kept: ``.getvalue()`` after it."""
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield tee

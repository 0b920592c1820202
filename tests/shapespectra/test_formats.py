"""The format table (shapespectra.formats.FORMATS): every part of every format, looped over the table,
so that a new format's module is exercised by these tests as it is registered."""

from __future__ import annotations

import io

import numpy as np
import pytest

import shapespectra as ss
from shapespectra.formats import EXPORT_FORMATS, FORMATS, KEEPERS, ONLY_GEOMETRY, READERS, sniff_format
from tests.shapespectra.test_assets import kept_files

READ_AND_WRITTEN = [name for name in FORMATS if name in READERS and name in EXPORT_FORMATS]


def test_the_views_are_the_tables_parts_in_its_order():
    for view, part in ((READERS, "reader"), (EXPORT_FORMATS, "writer"), (KEEPERS, "keeper")):
        assert list(view) == [name for name, f in FORMATS.items() if getattr(f, part) is not None]
        assert all(view[name] is getattr(FORMATS[name], part) for name in view)
    for name, f in FORMATS.items():
        assert f.reader or f.writer, name  # a format is read or written
        assert all(part.name == name for part in (f.reader, f.writer) if part is not None)
    with pytest.raises(ss.ParameterError, match=f"must be one of {', '.join(EXPORT_FORMATS)}, got 'off'"):
        EXPORT_FORMATS.lookup("off")  # read, never written
    with pytest.raises(KeyError):
        KEEPERS["stl"]


@pytest.mark.parametrize("fmt", READ_AND_WRITTEN)
def test_what_a_format_writes_its_reader_recognises_and_reads_back(cow, fmt):
    """Our writer, then our reader, by the content alone: the same faces (STL, a soup, the same
    triangles) and the positions to the precision the writer keeps."""
    data = ss.export_mesh(cow.vertices, cow.faces, fmt)
    assert sniff_format(data[: ss.formats.HEAD_BYTES], len(data)) == fmt
    mesh = ss.load_mesh(data)
    assert mesh.report["format"] == fmt
    keeps = (
        np.finfo(EXPORT_FORMATS[fmt].vertex_dtype).eps
        if EXPORT_FORMATS[fmt].vertex_dtype != "float64"
        else 1e-10
    )
    extent = np.ptp(cow.vertices)
    if fmt == "stl":
        corners = np.sort(mesh.vertices[mesh.faces].reshape(-1, 3), axis=0)
        np.testing.assert_allclose(
            corners, np.sort(cow.vertices[cow.faces].reshape(-1, 3), axis=0), atol=keeps * extent
        )
        return
    np.testing.assert_array_equal(mesh.faces, cow.faces)
    assert np.abs(mesh.vertices - cow.vertices).max() <= keeps * extent


def test_every_keeper_has_a_kept_file_under_test_and_keeps_it():
    """Each format with a keeper keeps a file that holds more than geometry, and with every gain
    at 1 writes its positions back (to the precision of the file's own numbers)."""
    files = kept_files()
    assert {fmt for _, fmt in files.values()} == set(KEEPERS)
    for kind, (source, fmt) in files.items():
        mesh = ss.load_mesh(source, fmt)
        entry, plan, _ = ss.formats.examine(io.BytesIO(source), mesh.report, mesh.vertices, mesh.faces)
        assert entry == {"format": fmt, "kept": True, "notes": entry["notes"]} and plan.format == fmt, kind
        again = ss.load_mesh(ss.formats.asset_from_plan(source, plan, mesh.faces).write(mesh.vertices), fmt)
        assert np.abs(again.vertices - mesh.vertices).max() <= 1e-6 * np.ptp(mesh.vertices), kind


@pytest.mark.parametrize("fmt", [name for name in READ_AND_WRITTEN])
def test_a_file_of_bare_geometry_is_not_kept_and_says_why(cow, fmt):
    """What our writers write holds only geometry (a GLB aside: its scene is kept): the report
    says why it is not kept, in the words of its format's entry."""
    data = ss.export_mesh(cow.vertices, cow.faces, fmt)
    mesh = ss.load_mesh(data, fmt)
    entry, plan, _ = ss.formats.examine(io.BytesIO(data), mesh.report, mesh.vertices, mesh.faces)
    if fmt == "glb":
        assert entry["kept"] and plan is not None
        return
    expected = FORMATS[fmt].not_kept if fmt not in KEEPERS else ONLY_GEOMETRY
    assert entry == {"format": fmt, "kept": False, "reason": expected} and plan is None


@pytest.mark.parametrize("fmt", [name for name in READERS if name not in KEEPERS])
def test_a_format_without_a_keeper_says_why_in_its_own_words(fmt):
    entry, plan, _ = ss.formats.examine(
        io.BytesIO(b""), {"format": fmt}, np.zeros((0, 3)), np.zeros((0, 3), int)
    )
    assert entry == {"format": fmt, "kept": False, "reason": FORMATS[fmt].not_kept} and plan is None
    assert FORMATS[fmt].not_kept


def test_the_command_lines_help_and_the_services_listing_read_the_table():
    from service.routes.formats import list_formats
    from shapespectra.cli import build_parser

    decompose = build_parser()._subparsers._group_actions[0].choices["decompose"]
    assert f"a mesh file: {', '.join(READERS)}" in " ".join(decompose.format_help().split())
    listed = list_formats()
    assert list(listed.read) == list(READERS) and list(listed.write) == list(EXPORT_FORMATS)
    assert {name: w.media_type for name, w in listed.write.items()} == {
        name: w.media_type for name, w in EXPORT_FORMATS.items()
    }

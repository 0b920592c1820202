"""The package's public names: imported when first used (``shapespectra/__init__.py``), and the
same names in the block a type checker reads."""

from __future__ import annotations

import ast
from pathlib import Path

import shapespectra as ss


def test_the_names_a_type_checker_sees_are_the_public_ones():
    tree = ast.parse(Path(ss.__file__).read_text())
    (block,) = [
        node for node in tree.body if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING"
    ]
    seen = [alias.asname or alias.name for node in block.body for alias in node.names]
    assert sorted(seen) == sorted(ss.__all__) and len(set(seen)) == len(seen)


def test_every_public_name_is_its_modules_own():
    import importlib

    for name in ss.__all__:
        value = getattr(ss, name)
        if name in ss._SUBMODULES:
            assert value is importlib.import_module(f"shapespectra.{name}")
        else:
            assert value is getattr(importlib.import_module(f"shapespectra.{ss._MODULE_OF[name]}"), name)


def test_any_module_of_the_package_is_an_attribute_and_nothing_else_is():
    import subprocess
    import sys

    script = (
        "import shapespectra as ss\n"
        "print(ss.operators.__name__, ss.filters.__name__, hasattr(ss, 'no_such_module'), hasattr(ss, '_private'))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["shapespectra.operators", "shapespectra.filters", "False", "False"]

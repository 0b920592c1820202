#!/usr/bin/env bash
# The project's two entry points on a fresh machine (Python 3.11+):
#   bash dev.sh demo   install into .venv, decompose and filter the bundled example, print where it went
#   bash dev.sh test   install into .venv with the test extras, run ruff and the whole test suite
set -euo pipefail
cd "$(dirname "$0")"

python=${PYTHON:-python3}
if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
    echo "dev.sh: needs Python 3.11 or newer as \$PYTHON or python3" >&2
    exit 1
fi

install() {
    # Reinstall only when pyproject.toml changed since the last install.
    local stamp=.venv/.installed-$(sha256sum pyproject.toml | cut -c1-16)
    if [[ ! -x .venv/bin/python ]]; then
        "$python" -m venv .venv
    fi
    if [[ ! -f $stamp ]]; then
        .venv/bin/python -m pip install --quiet --upgrade pip
        .venv/bin/python -m pip install --quiet -e ".[test]"
        rm -f .venv/.installed-*
        touch "$stamp"
    fi
}

case "${1:-}" in
    demo)
        install
        .venv/bin/shapespectra demo -o demo-output
        echo "the GLBs open in any glTF viewer (Blender, MeshLab, three.js editor)"
        ;;
    test)
        install
        .venv/bin/ruff check shapespectra tests bench docs
        .venv/bin/ruff format --check shapespectra tests bench docs
        .venv/bin/python -m pytest "${@:2}"
        ;;
    *)
        echo "usage: bash dev.sh demo | test [pytest args]" >&2
        exit 2
        ;;
esac

#!/usr/bin/env bash
# The project's entry points on a fresh machine (Python 3.11+), each installing into .venv first
# (the library with its service extra, and the test tools):
#   bash dev.sh serve  the service: API, one worker, embedded Redis unless REDIS_URL is set
#   bash dev.sh test   ruff and the whole test suite (and the glTF validator, with npm, when node is here)
#   bash dev.sh demo   decompose and filter the bundled example offline, print where the files went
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
        .venv/bin/python -m pip install --quiet -e ".[service,test]"
        rm -f .venv/.installed-*
        touch "$stamp"
    fi
}

case "${1:-}" in
    serve)
        install
        .venv/bin/shapespectra serve "${@:2}"
        ;;
    demo)
        install
        .venv/bin/shapespectra demo -o demo-output
        echo "the GLBs open in any glTF viewer (Blender, MeshLab, three.js editor)"
        ;;
    test)
        install
        if [[ ! -x /usr/bin/chromium ]] && command -v apt-get >/dev/null && [[ $(id -u) == 0 ]]; then
            # the browser test drives Debian's chromium (Playwright's own browser download is not used)
            apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
        fi
        if command -v npm >/dev/null && [[ ! tests/gltf/node_modules/.installed -nt tests/gltf/package-lock.json ]]; then
            # the Khronos glTF validator, which the tests run on every GLB the project writes
            npm ci --silent --no-audit --no-fund --prefix tests/gltf && touch tests/gltf/node_modules/.installed
        fi
        .venv/bin/ruff check shapespectra store service worker supervisor tests bench docs
        .venv/bin/ruff format --check shapespectra store service worker supervisor tests bench docs
        .venv/bin/python -m pytest "${@:2}"
        ;;
    *)
        echo "usage: bash dev.sh serve [--port P --workers N] | test [pytest args] | demo" >&2
        exit 2
        ;;
esac

#!/usr/bin/env bash
# The project's entry points on a fresh machine (Python 3.11+), each installing into .venv first
# (the library with its service extra, and the test tools):
#   bash dev.sh serve  the service: API, one worker, embedded Redis unless REDIS_URL is set
#   bash dev.sh test   ruff and the whole test suite (and the glTF validator, with npm, when node is here)
#   bash dev.sh demo   decompose and filter the bundled example offline, print where the files went
#   bash dev.sh deploy [down [-v]]  the compose deployment in containers (podman, or docker): see deploy()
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
    # The checkout's bytecode, written now: where PYTHONDONTWRITEBYTECODE is set (CI images, this
    # project's machines), an editable install otherwise compiles every module in every process,
    # at each command's start (bench/README.md, "Cold start"). Quick when nothing changed.
    .venv/bin/python -m compileall -q shapespectra service worker store supervisor >/dev/null
    # numba's kernels too, into the checkout's cache (beside the code), once: else the first
    # processes a command starts (an API, its workers, a test run's) each compile them at once
    if [[ -z ${NUMBA_CACHE_DIR:-} ]] && ! compgen -G "shapespectra/__pycache__/*.nbi" >/dev/null; then
        .venv/bin/python -c "from shapespectra.decomposition import compile_kernels; compile_kernels()"
    fi
}

generate_tls() {
    # A CA of this deployment and the Redis servers' certificate for the names compose gives them.
    local dir=$1
    [[ -s $dir/ca.crt && -s $dir/redis.crt && -s $dir/redis.key ]] && return
    command -v openssl >/dev/null || { echo "dev.sh deploy: REDIS_TLS=1 needs openssl" >&2; exit 1; }
    mkdir -p "$dir"
    openssl req -x509 -newkey rsa:2048 -nodes -days 825 -subj "/CN=shapespectra deployment CA" \
        -keyout "$dir/ca.key" -out "$dir/ca.crt" 2>/dev/null
    openssl req -newkey rsa:2048 -nodes -subj "/CN=redis" -keyout "$dir/redis.key" -out "$dir/redis.csr" 2>/dev/null
    printf 'subjectAltName=DNS:redis-queue,DNS:redis-cache,DNS:localhost,IP:127.0.0.1\n' >"$dir/san.ext"
    openssl x509 -req -in "$dir/redis.csr" -CA "$dir/ca.crt" -CAkey "$dir/ca.key" -CAcreateserial \
        -days 825 -extfile "$dir/san.ext" -out "$dir/redis.crt" 2>/dev/null
    rm -f "$dir/redis.csr" "$dir/san.ext" "$dir/ca.srl"
    # the servers run as Debian's redis user: the key must be readable in the container; the
    # deployment's folder (mode 700) keeps it from other users of this machine
    chmod 644 "$dir/redis.key" "$dir/redis.crt" "$dir/ca.crt"
}

deploy() {
    # The compose deployment (docker-compose.yml) in containers, detached: the queue's Redis (AOF),
    # the cache's Redis (maxmemory), the API on 127.0.0.1:$API_PORT and $WORKERS worker containers.
    # Builds the images (deploy/build-image.sh; with DEPLOY_BUILD=0 only when missing), makes the
    # Redis password (kept in $DEPLOY_DIR/redis-password, mode 600, unless REDIS_PASSWORD is set)
    # and, with REDIS_TLS=1, a CA and the servers' certificate ($DEPLOY_DIR/tls: rediss://
    # everywhere). `down` removes every container and the network (`down -v` the Redis volumes too).
    # A deployment is this checkout's: its project name, its image tag and its base folder carry
    # the checkout's id (the first 8 hex digits of the sha256 of its path), so two clones deploy
    # side by side and each `down` removes its own.
    # Environment: WORKERS (2), API_PORT (8000; a port in use by anything but this deployment is
    # refused), COMPOSE_PROJECT_NAME (shapespectra-ID), ENGINE (podman|docker), IMAGE
    # (localhost/shapespectra-ID:latest), REDIS_IMAGE (redis:7 where BASE is set, else Debian's
    # redis-server built here), BASE, DEPLOY_DIR (.deploy), COMPOSE_FILE (docker-compose.yml[:more
    # files]), DEPLOY_TIMEOUT (seconds to wait for the API, 300).
    local checkout
    checkout=$(pwd -P | sha256sum | cut -c1-8)
    local project=${COMPOSE_PROJECT_NAME:-shapespectra-$checkout} port=${API_PORT:-8000} workers=${WORKERS:-2}
    local state=${DEPLOY_DIR:-.deploy}
    [[ $workers =~ ^[0-9]+$ ]] || { echo "dev.sh deploy: WORKERS must be a whole number, not '$workers'" >&2; exit 2; }
    [[ $port =~ ^[0-9]+$ ]] || { echo "dev.sh deploy: API_PORT must be a port number, not '$port'" >&2; exit 2; }
    local engine=${ENGINE:-}
    if [[ -z $engine ]]; then
        if command -v podman >/dev/null; then
            engine=podman
        elif command -v docker >/dev/null && docker info >/dev/null 2>&1; then
            engine=docker
        else
            echo "dev.sh deploy: needs podman (apt-get install podman runc) or docker with a running daemon" >&2
            exit 1
        fi
    fi
    engine=$(basename "$engine")
    local compose=() files=()
    IFS=: read -r -a files <<<"${COMPOSE_FILE:-docker-compose.yml}"
    if [[ $engine == podman ]]; then
        local podman_compose
        # the machine's podman-compose where it is 1.2 or newer (the deploy extra's pin: Debian
        # bookworm's 1.0.3 knows no --in-pod), else the venv's
        podman_compose=$(command -v podman-compose || true)
        local have
        have=$([[ -n $podman_compose ]] && "$podman_compose" --version 2>/dev/null \
            | sed -nE 's/^podman-composer? version:? +([0-9][0-9.]*).*/\1/p' | head -1 || true)
        if [[ -z $have || $(printf '%s\n' 1.2 "$have" | sort -V | head -1) != 1.2 ]]; then
            install && podman_compose=.venv/bin/podman-compose
        fi
        local hard_nofile
        hard_nofile=$(ulimit -Hn)
        [[ $hard_nofile == unlimited ]] && hard_nofile=1048576
        compose=("$podman_compose" --no-ansi --in-pod false -p "$project"
            --podman-run-args "--ulimit nofile=$hard_nofile:$hard_nofile --ulimit nproc=4096:4096")
        # crun refuses some kernels' hybrid cgroups; runc, where it is installed, runs everywhere
        command -v runc >/dev/null && compose+=(--podman-args "--runtime $(command -v runc)")
    else
        compose=(docker compose -p "$project")
    fi
    local redis_image=${REDIS_IMAGE:-}
    [[ -z $redis_image ]] && { [[ -n ${BASE:-} ]] && redis_image=redis:7 || redis_image=localhost/shapespectra-redis:bookworm; }
    export IMAGE=${IMAGE:-localhost/shapespectra-$checkout:latest} REDIS_IMAGE=$redis_image API_PORT=$port
    export BASE_DIR=${BASE_DIR:-$PWD/$state/base}  # (debootstrap's folder: this checkout's)
    if [[ ${REDIS_TLS:-0} == 1 ]]; then
        generate_tls "$state/tls"
        export REDIS_SCHEME=rediss REDIS_TLS_DIR
        REDIS_TLS_DIR=$(cd "$state/tls" && pwd)
        [[ " ${files[*]} " == *" deploy/compose.tls.yml "* ]] || files+=(deploy/compose.tls.yml)
    fi
    local file
    for file in "${files[@]}"; do compose+=(-f "$file"); done

    if [[ ${1:-} == down ]]; then
        [[ -z ${2:-} || ${2:-} == -v ]] || { echo "usage: bash dev.sh deploy down [-v]" >&2; exit 2; }
        # By the project's label, not by compose's list: compose down forgets the scaled workers.
        local label=label=com.docker.compose.project=$project ids
        ids=$("$engine" ps -a -q --filter "$label")
        local removed
        removed=$(wc -w <<<"$ids")
        if [[ -n $ids ]]; then
            local depend=()
            [[ $engine == podman ]] && depend=(--depend)  # the API and workers require the Redis servers
            # shellcheck disable=SC2086
            "$engine" rm -f "${depend[@]}" $ids >/dev/null 2>&1 || true
        fi
        local network=""
        "$engine" network rm "${project}_default" >/dev/null 2>&1 && network=" and its network"
        local volumes=""
        if [[ ${2:-} == -v ]]; then
            volumes=$("$engine" volume ls -q --filter "$label")
            # shellcheck disable=SC2086
            [[ -z $volumes ]] || "$engine" volume rm -f $volumes >/dev/null
        fi
        local left
        left=$("$engine" ps -a -q --filter "$label" | wc -l)
        if ((left > 0)); then
            echo "dev.sh deploy down: $left containers of $project are left: $engine ps -a --filter $label" >&2
            exit 1
        fi
        echo "dev.sh deploy down: removed the $removed containers of $project$network$([[ -n $volumes ]] && echo ", and its volumes ($(wc -w <<<"$volumes"))")"
        return
    fi
    [[ -z ${1:-} ]] || { echo "usage: bash dev.sh deploy [down [-v]]" >&2; exit 2; }
    # the port: free, or this deployment's own API already on it (compose up then recreates it)
    local ours
    ours=$("$engine" ps --filter "label=com.docker.compose.project=$project" \
        --filter "label=com.docker.compose.service=api" --format '{{.Ports}}' 2>/dev/null || true)
    if [[ $ours != *"127.0.0.1:$port->"* ]] && ! "$python" -c 'import socket, sys; s = socket.socket(); s.bind(("127.0.0.1", int(sys.argv[1])))' "$port" 2>/dev/null; then
        echo "dev.sh deploy: port $port is in use (another deployment or program: ss -ltnp 'sport = :$port'); set API_PORT to a free one" >&2
        exit 2
    fi

    mkdir -p "$state" && chmod 700 "$state"
    if [[ -z ${REDIS_PASSWORD:-} ]]; then
        if [[ ! -s $state/redis-password ]]; then
            (umask 077 && "$python" -c 'import secrets; print(secrets.token_hex(24))' >"$state/redis-password")
        fi
        REDIS_PASSWORD=$(<"$state/redis-password")
    fi
    [[ $REDIS_PASSWORD =~ ^[A-Za-z0-9._~-]+$ ]] || {
        echo "dev.sh deploy: REDIS_PASSWORD may hold letters, digits and . _ ~ - only (it goes into URLs)" >&2
        exit 2
    }
    export REDIS_PASSWORD
    # the checkout's image, built each time (one built from the same inputs is kept as it is) so
    # that a deployment never runs older code than the checkout's; DEPLOY_BUILD=0 takes $IMAGE as it is
    if [[ ${DEPLOY_BUILD:-1} != 0 ]] || ! "$engine" image inspect "$IMAGE" >/dev/null 2>&1; then
        ENGINE=$engine bash deploy/build-image.sh app
    fi
    if [[ $REDIS_IMAGE == localhost/shapespectra-redis:* ]] && ! "$engine" image inspect "$REDIS_IMAGE" >/dev/null 2>&1; then
        ENGINE=$engine bash deploy/build-image.sh redis
    fi
    "${compose[@]}" up -d --no-build --scale "worker=$workers" >"$state/up.log" 2>&1 || {
        tail -20 "$state/up.log" >&2
        echo "dev.sh deploy: compose up failed (all of it in $state/up.log)" >&2
        exit 1
    }
    # fewer workers than the last time: podman-compose's --scale adds containers, never removes them
    local name index
    for name in $("$engine" ps -a --filter "label=com.docker.compose.project=$project" \
        --filter "label=com.docker.compose.service=worker" --format '{{.Names}}'); do
        index=${name##*_}
        [[ $index =~ ^[0-9]+$ ]] && ((index > workers)) && "$engine" rm -f "$name" >/dev/null 2>&1
    done
    local url=http://127.0.0.1:$port deadline=$((SECONDS + ${DEPLOY_TIMEOUT:-300}))
    # ready: /readyz answers, with every worker registered (their health checks then pass at once)
    until "$python" -c 'import json, sys, urllib.request; r = json.load(urllib.request.urlopen(sys.argv[1] + "/readyz", timeout=3)); sys.exit(r.get("workers", 0) < int(sys.argv[2]))' "$url" "$workers" 2>/dev/null; do
        if ((SECONDS > deadline)); then
            "${compose[@]}" logs --tail 20 api >&2 || true
            echo "dev.sh deploy: $url/readyz did not answer in ${DEPLOY_TIMEOUT:-300} s (bash dev.sh deploy down removes it)" >&2
            exit 1
        fi
        sleep 1
    done
    if [[ $engine == podman ]]; then
        # podman runs health checks from systemd timers; where no systemd runs them a container's
        # health stays "starting": run each one once now, so that `podman ps` says what is true
        local id
        for id in $("$engine" ps -q --filter "label=com.docker.compose.project=$project"); do
            "$engine" healthcheck run "$id" >/dev/null 2>&1 || true
        done
    fi
    echo "dev.sh deploy: $project is up with $workers workers ($engine): $url (API docs $url/docs)"
    [[ -s $state/redis-password && $REDIS_PASSWORD == "$(<"$state/redis-password")" ]] \
        && echo "dev.sh deploy: the Redis password is in $state/redis-password (mode 600)"
    echo "dev.sh deploy: bash dev.sh deploy down removes every container (down -v the Redis data too)"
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
        # what the suite drives, from Debian's packages where apt is here and we are root: chromium
        # for the browser test (Playwright's own download is not used); podman, runc and
        # debootstrap for the container tests, which build their images on a Debian base made here
        missing=()
        [[ -x /usr/bin/chromium ]] || missing+=(chromium)
        for tool in podman runc debootstrap; do command -v $tool >/dev/null || missing+=($tool); done
        if ((${#missing[@]})) && command -v apt-get >/dev/null && [[ $(id -u) == 0 ]]; then
            apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
        fi
        if command -v npm >/dev/null && [[ ! tests/gltf/node_modules/.installed -nt tests/gltf/package-lock.json ]]; then
            # the Khronos glTF validator, which the tests run on every GLB the project writes
            npm ci --silent --no-audit --no-fund --prefix tests/gltf && touch tests/gltf/node_modules/.installed
        fi
        .venv/bin/ruff check shapespectra store service worker supervisor tests bench docs
        .venv/bin/ruff format --check shapespectra store service worker supervisor tests bench docs
        # a worker per core, up to 4 (pytest-xdist; tests/conftest.py says which tests share one)
        .venv/bin/python -m pytest -n auto --maxprocesses 4 --dist loadgroup "${@:2}"
        ;;
    deploy)
        deploy "${@:2}"
        ;;
    *)
        echo "usage: bash dev.sh serve [--port P --workers N] | test [pytest args] | demo | deploy [down [-v]]" >&2
        exit 2
        ;;
esac

#!/usr/bin/env bash
# Build the shapespectra image with podman (or docker), from a local Debian bookworm base made with
# debootstrap when no registry can be pulled from (or from BASE, e.g. python:3.11-slim, when set).
#   bash deploy/build-image.sh                    shapespectra:latest on localhost/debian-python:bookworm,
#                                                 with ?compress=meshopt (meshoptimizer compiled in the
#                                                 build stage; the final image has no compiler)
#   BASE=python:3.11-slim bash deploy/build-image.sh
#   EXTRAS=service bash deploy/build-image.sh     without meshopt (no compiler in the build stage either)
#   bash deploy/build-image.sh redis              localhost/shapespectra-redis:bookworm, Debian's redis-server
#                                                 on the same base (deploy/redis.Containerfile), for compose
#   bash deploy/build-image.sh app --digest       prints the digest of its inputs (inputs_digest) and builds
#                                                 nothing but the base, where missing (its id is an input)
# Environment: ENGINE (podman|docker), IMAGE (default shapespectra:latest), BASE, EXTRAS (default
# service,meshopt), BASE_DIR (where the base's root is debootstrapped, default a folder of its own
# under /var/tmp; the making of the base is locked, so two builds at once make it once),
# MIRROR (default: the first Debian mirror apt uses here), CA (the CA bundle pip uses: pip's `cert`
# setting, handed to the install step as a build secret, never copied into the image), REBUILD=1
# (build even when the image was built from these very inputs: see inputs_digest).
set -euo pipefail
cd "$(dirname "$0")/.."

engine=${ENGINE:-$(command -v podman || command -v docker || true)}
if [[ -z $engine ]]; then
    echo "build-image.sh: needs podman or docker (apt-get install podman)" >&2
    exit 1
fi
target=${1:-app}
case $target in
    app) image=${IMAGE:-shapespectra:latest} ;;
    redis) image=${REDIS_IMAGE:-localhost/shapespectra-redis:bookworm} ;;
    *) echo "usage: bash deploy/build-image.sh [app|redis] [--digest]" >&2; exit 2 ;;
esac
debian_base=localhost/debian-python:bookworm
base=${BASE:-$debian_base}
run_flags=()
if [[ $(basename "$engine") == podman ]]; then
    # runc: crun refuses hybrid cgroups; the ulimits: podman's defaults exceed some machines' limits
    run_flags=(--runtime runc --ulimit "nofile=$(ulimit -Hn):$(ulimit -Hn)" --ulimit "nproc=4096:4096")
fi

has_image() { "$engine" image exists "$1" 2>/dev/null || "$engine" image inspect "$1" >/dev/null 2>&1; }
if [[ $base == "$debian_base" ]] && ! has_image "$base"; then
    # one build makes the base, another waits for it and takes it (the lock is the machine's)
    exec 9>"${TMPDIR:-/tmp}/shapespectra-base.lock"
    flock 9
fi
if [[ $base == "$debian_base" ]] && ! has_image "$base"; then
    dir=${BASE_DIR:-$(mktemp -d /var/tmp/shapespectra-base.XXXXXX)}
    mirror=${MIRROR:-$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.sources 2>/dev/null \
        | grep -oE '^(URIs:|deb) +https?://[^ ]+/debian/?( |$)' | head -1 | grep -oE 'https?://[^ ]+' || true)}
    mirror=${mirror:-http://deb.debian.org/debian}
    echo "build-image.sh: making $base with debootstrap from $mirror in $dir" >&2
    command -v debootstrap >/dev/null || { echo "build-image.sh: needs debootstrap (apt-get install debootstrap)" >&2; exit 1; }
    start=$SECONDS
    rm -rf "$dir"
    debootstrap --variant=minbase --include=python3,python3-venv bookworm "$dir" "$mirror" | grep -E "^E:" >&2 || true
    [[ -x $dir/usr/bin/python3 ]] || { echo "build-image.sh: debootstrap failed" >&2; exit 1; }
    # what the image does not need: apt's downloads and lists, docs, manuals, locales
    rm -rf "$dir"/var/cache/apt/archives/*.deb "$dir"/var/lib/apt/lists/* "$dir"/usr/share/doc/* \
        "$dir"/usr/share/man/* "$dir"/usr/share/locale/* "$dir"/usr/share/info/*
    tar -C "$dir" -c . | "$engine" import --change 'CMD ["python3"]' - "$base" >/dev/null
    rm -rf "$dir"
    echo "build-image.sh: base made in $((SECONDS - start)) s" >&2
fi
exec 9>&-

ca=${CA:-${PIP_CERT:-}}
if [[ -z $ca ]] && command -v pip >/dev/null; then
    # (|| true: head closing the pipe early may kill sed with SIGPIPE, and pip config list may
    # fail; pipefail would make either this script's failure. No CA found is no secret, no error)
    ca=$(pip config list 2>/dev/null | sed -nE "s/^[^=]*\.cert='([^']+)'$/\1/p" | head -1 || true)
fi
secret=()
if [[ -n $ca && -s $ca ]]; then
    secret=(--secret "id=ca,src=$ca")
fi
format=()
[[ $(basename "$engine") == podman ]] && format=(--format docker)  # OCI images have no HEALTHCHECK
if [[ $target == redis ]]; then
    containerfile=deploy/redis.Containerfile context=deploy args=(--build-arg "BASE=$base")
else
    containerfile=Dockerfile context=. args=(--build-arg "BASE=$base" --build-arg "EXTRAS=${EXTRAS:-service,meshopt}")
fi

inputs_digest() {
    # Everything the build reads, hashed: the engine, the build arguments, the base image's id, the
    # Containerfile, the ignore file, and every file its COPY lines take from the context (path,
    # mode and content, bytecode left out as .dockerignore leaves it out). An image labelled with
    # the same digest was built from identical inputs; any other difference builds again.
    (
        printf '%s\n' "$(basename "$engine")" "${args[@]}"
        "$engine" image inspect --format '{{.Id}}' "$base" 2>/dev/null || echo "$base"
        cd "$context"
        cat "$(basename "$containerfile")" .dockerignore 2>/dev/null || true
        local files
        files=$(awk '$1 == "COPY" && $2 !~ /^--/ { for (i = 2; i < NF; i++) print $i }' "$(basename "$containerfile")" \
            | sort -u | xargs -r -I{} find {} -type f ! -path '*/__pycache__/*' ! -name '*.pyc' | LC_ALL=C sort)
        # (a Containerfile that copies nothing from its context, as the redis one, has no files:
        # a here-string would still hand xargs one empty name)
        if [[ -n $files ]]; then
            xargs -d '\n' stat -c '%a %n' <<<"$files"
            xargs -d '\n' sha256sum <<<"$files"
        fi
    ) | sha256sum | cut -c1-64
}
label=org.shapespectra.inputs
digest=$(inputs_digest)
if [[ ${2:-} == --digest ]]; then
    echo "$digest"
    exit 0
fi
if [[ ${REBUILD:-0} != 1 ]]; then
    if [[ $("$engine" image inspect --format "{{index .Config.Labels \"$label\"}}" "$image" 2>/dev/null) == "$digest" ]]; then
        echo "build-image.sh: $image is up to date: built from these very inputs (REBUILD=1 builds it anyway)" >&2
        exit 0
    fi
    # another checkout's image of these very inputs (a clone, a worktree); the label is the final
    # stage's, so no intermediate image of a build carries it (awk reads every line: `head -1`
    # would leave the engine a closed pipe, and pipefail the script)
    same=$("$engine" images --filter "label=$label=$digest" --format '{{.ID}}' 2>/dev/null | awk 'NR == 1')
    if [[ -n $same ]]; then
        "$engine" tag "$same" "$image"
        echo "build-image.sh: $image is image $same, built from these very inputs (REBUILD=1 builds it anyway)" >&2
        exit 0
    fi
fi
start=$SECONDS
"$engine" build "${format[@]}" "${run_flags[@]}" "${secret[@]}" "${args[@]}" --build-arg "INPUTS=$digest" \
    -t "$image" -f "$containerfile" "$context"
echo "build-image.sh: $image built in $((SECONDS - start)) s, $("$engine" image inspect --format '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1/1e6}')" >&2

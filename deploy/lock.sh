#!/usr/bin/env bash
# deploy/requirements.lock from an image deploy/build-image.sh made: every distribution it holds
# (but the project and pip's own), pinned. After a change of pyproject.toml's requirements:
#   bash deploy/build-image.sh && bash deploy/lock.sh        (then rebuild: the image takes the pins)
# A new requirement is first installed at the newest version in range; the lock then keeps it.
# Environment: ENGINE (podman|docker), IMAGE (default shapespectra:latest).
set -euo pipefail
cd "$(dirname "$0")/.."
engine=${ENGINE:-$(command -v podman || command -v docker || true)}
[[ -n $engine ]] || { echo "lock.sh: needs podman or docker" >&2; exit 1; }
run_flags=()
if [[ $(basename "$engine") == podman ]]; then
    run_flags=(--runtime runc --ulimit "nofile=$(ulimit -Hn):$(ulimit -Hn)" --ulimit "nproc=4096:4096" --no-healthcheck)
fi
pins=$("$engine" run -i --rm "${run_flags[@]}" --entrypoint python3 "${IMAGE:-shapespectra:latest}" - <<'PY'
import importlib.metadata as metadata

own = {"shapespectra", "pip", "setuptools", "wheel"}
pins = {d.metadata["Name"].lower(): f"{d.metadata['Name']}=={d.version}" for d in metadata.distributions()}
print("\n".join(pins[name] for name in sorted(pins) if name not in own))
PY
)
{
    sed -n '/^#/p' deploy/requirements.lock
    echo "$pins"
} >deploy/requirements.lock.new
mv deploy/requirements.lock.new deploy/requirements.lock
echo "lock.sh: $(grep -vc '^#' deploy/requirements.lock) pins in deploy/requirements.lock"

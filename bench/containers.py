"""Throughput of the containers deployment: decompositions per minute with 1, 2 and 4 worker
containers on the same queue, the same batch of jobs each time.

    .venv/bin/python -m bench.containers              # 8 m1 decompositions of homer (6,002 vertices)
    .venv/bin/python -m bench.containers --workers 1 2 4 --jobs 8 --steps 200

Needs podman (or docker) as for ``bash dev.sh deploy``; brings up a deployment of its own (its own
project and port, plain Redis with a password), scales the workers between rounds and removes it
all at the end. Every round's jobs are new to the cache (their parameters differ from the other
rounds' by a millionth of m1's eps), so every one is computed.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from bench import report
from tests.conftest import DATA, container_engine
from tests.containers.deployment import Deployment


def one_round(deployment: Deployment, mesh_id: str, jobs: int, steps: int, round_number: int) -> float:
    """Seconds from the first POST to the last decomposition finished. Each job is new to the cache
    by its ``eps`` (m1's regularisation, 1e-3 by default), moved by a millionth per job: the same
    work in every round, none of it found computed."""
    start = time.monotonic()
    ids = [
        deployment.decompose(
            mesh_id, "m1", steps=steps, eps=1e-3 * (1 + 1e-6 * (round_number * jobs + i + 1))
        )
        for i in range(jobs)
    ]
    for decomposition_id in ids:
        deployment.wait_status(decomposition_id, {"finished"}, timeout=1800)
    return time.monotonic() - start


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.containers", description=__doc__)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--jobs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=200, help="m1 steps of each job")
    parser.add_argument("--mesh", type=Path, default=DATA / "homer.obj")
    parser.add_argument(
        "--compose",
        type=Path,
        nargs="*",
        default=[],
        help="more compose files (the workers' environment, say)",
    )
    report.add_write_flag(parser)
    args = parser.parse_args()
    engine = container_engine()
    if engine is None:
        raise SystemExit("bench.containers: needs podman or a Docker daemon")
    with tempfile.TemporaryDirectory() as state:
        image = os.environ.get("IMAGE", "shapespectra:latest")  # dev.sh deploy builds it when missing
        deployment = Deployment(
            engine,
            f"ssbench{os.getpid()}",
            Path(state),
            workers=args.workers[0],
            tls=False,
            image=image,
            more_compose=tuple(path.resolve() for path in args.compose),
        )
        rows = []
        try:
            for round_number, workers in enumerate(args.workers):
                deployment.up(workers=workers)
                deployment.wait_ready()
                while len(deployment.containers("worker")) > workers:  # compose up does not scale down
                    deployment.run("rm", "-f", deployment.containers("worker")[-1])
                deployment.wait_ready(workers=workers)
                deployment.wait_workers_listening()
                mesh_id = deployment.upload(args.mesh)
                seconds = one_round(deployment, mesh_id, args.jobs, args.steps, round_number)
                rows.append(
                    {
                        "workers": workers,
                        "jobs": args.jobs,
                        "seconds": seconds,
                        "per_minute": 60 * args.jobs / seconds,
                    }
                )
                print(f"{workers} workers: {args.jobs} jobs in {seconds:.1f} s", flush=True)
        finally:
            deployment.down()
    with report.recorded() as tables:
        more = f", with {' '.join(map(str, args.compose))}" if args.compose else ""
        print(
            f"\n{args.jobs} m1 decompositions of {args.mesh.name}, steps {args.steps}, {os.cpu_count()} cores{more}"
        )
        print("| workers | seconds | decompositions / min | speed-up |")
        print("|---|---|---|---|")
        for row in rows:
            print(
                f"| {row['workers']} | {row['seconds']:.1f} | {row['per_minute']:.1f} | {rows[0]['seconds'] / row['seconds']:.2f} |"
            )
    if args.write:
        report.write_section("containers", tables.getvalue())
    out = Path("bench/results")
    out.mkdir(parents=True, exist_ok=True)
    (out / "containers.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()

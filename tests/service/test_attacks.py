"""Each attack of the "safe on the open network" issue, against a real ``shapespectra serve``
(its upload readers, its uvicorn, its embedded Redis) on loopback: what it gets now, and the
service's memory while it runs. Marked slow and faults (they run in CI)."""

from __future__ import annotations

import asyncio
import io
import os
import re
import signal
import socket
import threading
import time
import zipfile

import httpx
import numpy as np
import pytest

from shapespectra.testing import polygon_file, strips_ply
from tests.conftest import COW, rss_mb, wait_until
from tests.samples import (
    CUBE_QUADS,
    CUBE_STRIPS,
    CUBE_V,
    gltf_naming,
    instanced_gltf,
    textured_glb,
)
from tests.service.conftest import ServeProcess, cmdline, cpu_seconds, descendants, idle

pytestmark = [pytest.mark.slow, pytest.mark.faults]

KEYS = ["tenant-a-key", "tenant-b-key", "tenant-c-key"]
A, B, C = ({"Authorization": f"Bearer {key}"} for key in KEYS)
SECRET = np.array([[7.25, 7.5, 7.75], [8.25, 7.5, 7.75], [7.25, 8.5, 7.75]], "<f4").tobytes()
"""What the planted files hold: 36 bytes, a triangle if read as positions."""


@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    """serve with two API keys, its temporary files in a folder of the test's (where files are
    planted beside them), short body deadlines and a read deadline of 4 s: the slow scene below
    takes 8.8 s to read on the project's AMD machine, a 58 MB OBJ of comments 0.44 s."""
    root = tmp_path_factory.mktemp("attacks")
    temp = root / "tmp"
    temp.mkdir()
    for name in ("secret.bin", "tmp.bin"):
        (temp / name).write_bytes(SECRET)
    (root / "secret.bin").write_bytes(SECRET)
    # code planted where serve runs: a reader that imported from its working folder would run it
    (root / "olefile.py").write_text(f"open({str(root / 'planted-code-ran')!r}, 'w').close()\n")
    running = ServeProcess(
        root / "data",
        workers=1,
        API_KEYS='["' + '","'.join(KEYS) + '"]',
        TMPDIR=str(temp),
        REQUEST_BODY_TIMEOUT_SECONDS="3",
        INTAKE_SECONDS="4",
        MAX_ACTIVE_JOBS_PER_CLIENT="1000",  # (a batch of a thousand items)
    ).start()
    running.temp, running.root = temp, root
    yield running
    running.stop()


def api_rss_mb(serve) -> float:
    """The API's memory: serve's own process (the API runs in it)."""
    return rss_mb(serve.proc.pid)


def readers(serve) -> list[int]:
    return [pid for pid in descendants(serve.proc.pid) if "service.intake" in cmdline(pid)]


def pool_counts(serve) -> dict[str, int]:
    """The API's own count of its readers (``shapespectra_intake_readers`` in /metrics): idle,
    busy and replaced."""
    text = httpx.get(f"{serve.url}/metrics", headers=A, timeout=10).text
    found = re.findall(r'^shapespectra_intake_readers\{state="(\w+)"\} (\S+)$', text, re.MULTILINE)
    (replaced,) = re.findall(r"^shapespectra_intake_readers_replaced (\S+)$", text, re.MULTILINE)
    return {**{state: int(float(value)) for state, value in found}, "replaced": int(float(replaced))}


def readers_ready(serve) -> list[int]:
    """The serve's two readers, once both are there and idle (their libraries imported, waiting
    for an upload): what a test that stopped one leaves the next."""
    wait_until(lambda: len(readers(serve)) == 2, 10, "two readers")
    pids = readers(serve)
    for pid in pids:
        wait_until(lambda pid=pid: idle(pid), 30, f"reader {pid} done importing, waiting", every=0)
    return pids


def upload(
    url: str, data: bytes, name: str, key: dict, raw: bool = False, timeout: float = 60
) -> httpx.Response:
    with httpx.Client(base_url=url, timeout=timeout) as client:
        if raw:
            fmt = name.rsplit(".", 1)[-1]
            return client.post(
                f"/v1/meshes?format={fmt}",
                content=data,
                headers={**key, "content-type": "application/octet-stream"},
            )
        return client.post("/v1/meshes", files={"file": (name, data)}, headers=key)


def test_no_upload_reads_a_file_beside_it(serve):
    """glTF and GLB naming a file planted beside the service's temporary files (and one folder
    up), small and past the 8 MB spool, by multipart and raw body: a 422 each, no byte back."""
    planted = [p.name for p in serve.temp.iterdir()]
    assert "secret.bin" in planted and "tmp.bin" in planted
    answers = []
    for uri in (
        "secret.bin",
        "tmp.bin",
        "../secret.bin",
        str(serve.temp / "secret.bin"),
        "file://" + str(serve.temp / "secret.bin"),
    ):
        for binary in (False, True):
            for padding in (0, 9 << 20):
                for raw in (False, True):
                    data = gltf_naming(uri, binary, padding)
                    answer = upload(serve.url, data, "scene.glb" if binary else "scene.gltf", A, raw)
                    answers.append((uri, binary, padding, raw, answer.status_code))
                    assert answer.status_code == 422, (uri, binary, padding, raw, answer.text[:300])
                    assert "external resource" in answer.json()["detail"]
                    assert b"7.25" not in answer.content and SECRET not in answer.content
    assert len(answers) == 40
    print(f"\n{len(answers)} uploads naming planted files: all 422, none read")


def test_two_tenants_keep_their_own_files(serve):
    red = textured_glb(np.full((8, 8, 3), (200, 0, 0), np.uint8))
    blue = textured_glb(np.full((8, 8, 3), (0, 0, 200), np.uint8))
    first, second = upload(serve.url, red, "red.glb", A), upload(serve.url, blue, "blue.glb", B)
    assert first.status_code == second.status_code == 201 and first.json() == second.json()
    mesh_id = first.json()["id"]
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        assert api.get(f"/v1/meshes/{mesh_id}/file", headers=A).content == red
        assert api.get(f"/v1/meshes/{mesh_id}/file", headers=B).content == blue
        assert api.delete(f"/v1/meshes/{mesh_id}", headers=B).status_code == 204
        assert api.get(f"/v1/meshes/{mesh_id}/file", headers=A).content == red
        assert api.get(f"/v1/meshes/{mesh_id}/file", headers=B).status_code == 404


POLYGON_FILES = [
    ("cube.obj", polygon_file("obj", CUBE_V, CUBE_QUADS.tolist()), 12, 6.0),
    ("cube.ply", polygon_file("ply", CUBE_V, CUBE_QUADS.tolist()), 12, 6.0),
    ("cube-binary.ply", polygon_file("ply", CUBE_V, CUBE_QUADS.tolist(), binary=True), 12, 6.0),
    ("cube.off", polygon_file("off", CUBE_V, CUBE_QUADS.tolist()), 12, 6.0),
    ("strips.ply", strips_ply(CUBE_V, CUBE_STRIPS), 12, 6.0),
    ("strips-binary.ply", strips_ply(CUBE_V, CUBE_STRIPS, binary=True), 12, 6.0),
    (
        "corners.obj",
        (
            "".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in CUBE_V)
            + "vt 0 0\nvn 0 0 1\n"
            + "".join("f " + " ".join(f"{i - 8}/-1/-1" for i in q) + "\n" for q in CUBE_QUADS)
        ).encode(),
        12,
        6.0,
    ),
    (
        "pyramid.obj",
        polygon_file(
            "obj",
            np.vstack(
                [
                    np.c_[
                        np.cos(np.linspace(0, 2 * np.pi, 6)[:-1]),
                        np.sin(np.linspace(0, 2 * np.pi, 6)[:-1]),
                        np.zeros(5),
                    ],
                    [[0, 0, 1]],
                ]
            ),
            [[4, 3, 2, 1, 0]] + [[i, (i + 1) % 5, 5] for i in range(5)],
        ),
        8,
        None,
    ),
]


@pytest.mark.parametrize("name, data, faces, area", POLYGON_FILES, ids=[f[0] for f in POLYGON_FILES])
def test_polygons_of_every_kind_read_right(serve, name, data, faces, area):
    answer = upload(serve.url, data, name, A)
    assert answer.status_code in (200, 201), answer.text
    assert answer.json()["faces"] == faces and answer.json()["components"] == 1
    if area is not None:
        assert answer.json()["area"] == pytest.approx(area, rel=1e-6)


def test_a_zip_bomb_is_refused_at_upload(serve):
    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist())
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        archive.writestr("cube.obj", cube)
        archive.writestr("texture.png", b"\0" * (1 << 30))  # 1 GiB of zeros, in about 1 MB
    bomb = buffer.getvalue()
    assert len(bomb) < 8 << 20  # (4.7 MB at the fastest compression, which the test can afford)
    before = api_rss_mb(serve)
    started = time.monotonic()
    answer = upload(serve.url, bomb, "bomb.zip", A)
    assert answer.status_code == 422 and "MAX_UPLOAD_BYTES" in answer.json()["detail"], answer.text
    assert time.monotonic() - started < 5
    assert api_rss_mb(serve) < before + 50
    print(f"\na {len(bomb) / 1e6:.1f} MB zip inflating to 1 GiB: 422 in {time.monotonic() - started:.2f} s")


def test_a_small_upload_is_served_beside_a_node_bomb_and_a_slow_scene(serve):
    """A 100,000-node glTF (tenant B's) is refused by its node count at once; a scene within the
    limits whose reading takes longer than INTAKE_SECONDS (10,000 nodes of a 162-vertex mesh,
    tenant A's) is cut at the deadline and its reader replaced; a small upload beside them
    (tenant C's) answers within 3 s."""
    bomb = instanced_gltf(100_000)
    slow = instanced_gltf(10_000, subdivisions=2)
    results = {}

    def send(name, data, key):
        started = time.monotonic()
        answer = upload(serve.url, data, f"{name}.gltf", key, timeout=60)
        results[name] = (
            answer.status_code,
            answer.json()["detail"] if answer.status_code >= 400 else "",
            time.monotonic() - started,
        )

    before = readers(serve)
    cpu = {pid: cpu_seconds(pid) for pid in before}
    peak = [0.0]
    threads = [threading.Thread(target=send, args=args) for args in (("bomb", bomb, B), ("slow", slow, A))]
    for thread in threads:
        thread.start()
    wait_until(lambda: busy_readers(cpu), 10, "a reader at work on the large uploads")
    small_started = time.monotonic()
    small = upload(serve.url, COW.read_bytes(), "cow.obj", C)
    small_seconds = time.monotonic() - small_started
    while any(thread.is_alive() for thread in threads):
        peak[0] = max(peak[0], rss_mb(serve.proc.pid, *readers(serve)))
        time.sleep(0.1)
    assert small.status_code in (200, 201) and small_seconds < 3, small_seconds
    status, detail, seconds = results["bomb"]
    assert status == 422 and "MAX_GLTF_NODES" in detail and seconds < 30, results["bomb"]
    status, detail, seconds = results["slow"]
    assert status == 422 and "INTAKE_SECONDS" in detail and seconds < 20, results["slow"]
    deadline = time.monotonic() + 10
    while len(readers(serve)) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    after = readers(serve)
    assert len(after) == 2 and set(after) != set(before)  # the slow scene's reader was replaced
    assert upload(serve.url, COW.read_bytes(), "cow.obj", A).status_code in (200, 201)
    print(
        f"\ncow beside a 100k-node glTF ({len(bomb) / 1e6:.1f} MB, 422 in {results['bomb'][2]:.2f} s) and a "
        f"slow 10k-node scene (422 at the deadline, {results['slow'][2]:.1f} s): cow in {small_seconds:.2f} s; "
        f"API and readers at most {peak[0]:.0f} MB"
    )


def test_a_reader_that_dies_is_replaced_and_the_next_upload_is_answered_on_its_merits(serve):
    slow = instanced_gltf(10_000, subdivisions=2)
    answer = {}
    thread = threading.Thread(target=lambda: answer.update(r=upload(serve.url, slow, "slow.gltf", A)))
    before = {pid: cpu_seconds(pid) for pid in readers(serve)}
    thread.start()
    busy = wait_until(lambda: busy_readers(before), 5, "a reader at work on the upload")
    os.kill(busy[0], signal.SIGKILL)
    thread.join(30)
    died = answer["r"]
    assert died.status_code == 422 and "died (signal 9)" in died.json()["detail"], died.text
    good = upload(serve.url, COW.read_bytes(), "cow.obj", A)
    assert good.status_code in (200, 201), good.text  # not told it ran out of memory
    readers_ready(serve)


def test_an_idle_reader_that_dies_is_replaced_before_the_next_upload_needs_it(serve):
    before = readers_ready(serve)
    counted = pool_counts(serve)
    assert counted["idle"] == 2 and counted["busy"] == 0, counted
    os.kill(before[0], signal.SIGKILL)
    wait_until(
        lambda: (now := pool_counts(serve))["replaced"] > counted["replaced"] and now["idle"] == 2,
        10,
        lambda: f"the API's readers replaced and idle again (it counts {pool_counts(serve)}, was {counted})",
    )
    after = readers(serve)
    assert len(after) == 2 and before[0] not in after and before[1] in after, (before, after)
    readers_ready(serve)  # the new one has imported its libraries
    for _ in range(4):  # whichever reader takes it, none is the dead one
        started = time.monotonic()
        good = upload(serve.url, COW.read_bytes(), "cow.obj", A)
        assert good.status_code in (200, 201), good.text
        assert time.monotonic() - started < 1.5  # (a reader started for it would take its import's second)


def busy_readers(before: dict[int, float]) -> list[int]:
    """The readers of ``before`` (pid: CPU seconds then) that have used 0.2 s of CPU since."""
    return [pid for pid, seconds in before.items() if cpu_seconds(pid) > seconds + 0.2]


def test_a_client_that_hangs_up_frees_its_reader(serve):
    slow = instanced_gltf(10_000, subdivisions=2)
    cpu = {pid: cpu_seconds(pid) for pid in readers(serve)}
    before = set(cpu)
    body = (
        b'--B\r\nContent-Disposition: form-data; name="file"; filename="slow.gltf"\r\n\r\n'
        + slow
        + b"\r\n--B--\r\n"
    )
    with socket.create_connection(("127.0.0.1", serve.port)) as s:
        s.sendall(
            b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nAuthorization: "
            + A["Authorization"].encode()
            + b"\r\nContent-Type: multipart/form-data; boundary=B\r\nContent-Length: "
            + str(len(body)).encode()
            + b"\r\n\r\n"
            + body
        )
        wait_until(lambda: busy_readers(cpu), 10, "a reader at work on the upload")
    hung_up = time.monotonic()
    deadline = hung_up + 3
    while set(readers(serve)) & before == before and time.monotonic() < deadline:
        time.sleep(0.05)
    gone = before - set(readers(serve))
    assert gone, "the reader of an upload whose client left was not stopped"
    print(
        f"\nthe reader of a hung-up upload was stopped {time.monotonic() - hung_up:.2f} s after the client left"
    )
    readers_ready(serve)


def test_an_obj_padded_with_comments_does_not_grow_the_api(serve):
    textured = (
        "".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in CUBE_V)
        + "vt 0 0\n"
        + "".join("f " + " ".join(f"{i + 1}/1" for i in q) + "\n" for q in CUBE_QUADS)
    ).encode()
    # 29 MB: read within the module's 4 s read deadline on a slow machine (58 MB was not), and
    # larger than the bound, so that an API holding the file once fails
    padded = textured + (b"# padding padding padding padding padding padding padding\n" * 500_000)
    assert len(padded) > 28e6
    before = api_rss_mb(serve)
    answer = upload(serve.url, padded, "padded.obj", A)
    assert answer.status_code in (200, 201) and answer.json()["report"]["asset"]["kept"], answer.text
    grown = api_rss_mb(serve) - before
    assert grown < 20, grown
    print(f"\na {len(padded) / 1e6:.0f} MB OBJ of comments (its file kept): the API grew by {grown:.0f} MB")


def test_megabytes_of_headers_are_refused_and_cost_nothing(serve):
    before = api_rss_mb(serve)
    answers, peak = [], [before]

    def send() -> None:
        with socket.create_connection(("127.0.0.1", serve.port)) as s:
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
            try:
                for _ in range(64):  # 2 MB of headers, 32 KB at a time
                    s.sendall(b"X-Padding: " + b"a" * 32_000 + b"\r\n")
            except OSError:
                pass  # closed by the server
            s.settimeout(5)
            try:
                answers.append(s.recv(200))
            except OSError:
                answers.append(b"")

    threads = [threading.Thread(target=send) for _ in range(20)]
    for thread in threads:
        thread.start()
    while any(thread.is_alive() for thread in threads):
        peak[0] = max(peak[0], api_rss_mb(serve))
        time.sleep(0.05)
    assert sum(a.startswith(b"HTTP/1.1 431") for a in answers) >= 18, answers
    assert peak[0] - before < 100, (before, peak)
    assert httpx.get(f"{serve.url}/healthz").status_code == 200
    print(
        f"\n20 connections of 2 MB of headers: {sum(a.startswith(b'HTTP/1.1 431') for a in answers)} answered 431; the API grew by {peak[0] - before:.0f} MB at most"
    )


def test_headers_pipelined_behind_a_complete_request_are_counted(serve):
    """Header bytes were counted per read and forgotten when a request completed: 70 kB of headers
    pipelined behind a complete request in the same read passed. The connection is answered 431
    and closed; the oversized request is not served."""
    second = b"GET /readyz HTTP/1.1\r\nHost: x\r\nX-Padding: " + b"a" * 70_000 + b"\r\n\r\n"
    serve.new_log()
    with socket.create_connection(("127.0.0.1", serve.port)) as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" + second)
        s.settimeout(5)
        answers = b""
        try:
            while b"HTTP/1.1 431" not in answers:
                chunk = s.recv(65536)
                if not chunk:
                    break
                answers += chunk
        except OSError:
            pass
    assert b"HTTP/1.1 431" in answers and b"MAX_HEADER_BYTES" in answers, answers[:300]
    assert httpx.get(f"{serve.url}/healthz").status_code == 200  # (the first request's answer is done by now)
    assert "Traceback" not in serve.log, serve.log[-3000:]  # its answer was not written after the 431's EOF
    assert b"x-content-type-options: nosniff" in answers.split(b"HTTP/1.1 431", 1)[1]
    assert b'"workers"' not in answers  # (what /readyz answers)


def test_a_thousand_trickling_bodies_leave_the_probes_answering(serve):
    sockets = []
    for _ in range(1000):
        s = socket.create_connection(("127.0.0.1", serve.port))
        s.sendall(
            b"POST /v1/meshes?format=obj HTTP/1.1\r\nHost: x\r\nAuthorization: "
            + A["Authorization"].encode()
            + b"\r\nContent-Type: application/octet-stream\r\nContent-Length: 1000000\r\n\r\nv"
        )
        sockets.append(s)
    # the probes while the bodies trickle, not while the server accepts the thousand connections
    # (on a slow machine the first probe waited 1.0 s behind that burst)
    time.sleep(1.0)
    latencies, others = [], []
    started = time.monotonic()
    with httpx.Client(base_url=serve.url, timeout=5) as probe:
        while time.monotonic() - started < 5:
            t = time.perf_counter()
            assert probe.get("/healthz").status_code == 200
            latencies.append(time.perf_counter() - t)
            assert probe.get("/readyz").status_code == 200
            other = probe.get("/v1/methods", headers=A)
            others.append(other.status_code)
            assert other.headers["x-content-type-options"] == "nosniff"  # (uvicorn's own 503 too)
            for s in sockets:
                try:
                    s.send(b" ")
                except OSError:
                    pass
            time.sleep(0.5)
    cut = 0
    for s in sockets:
        s.settimeout(2)
        try:
            cut += s.recv(64).startswith(b"HTTP/1.1 408")
        except OSError:
            pass
        s.close()
    # the first probe waits behind the burst of accepts (1.4 s on a slow machine); every next one
    # is answered at once while the thousand bodies trickle
    assert latencies[0] < 5 and max(latencies[1:]) < 1.0, latencies
    assert cut > 900, cut  # cut off once slower than REQUEST_BODY_MIN_RATE past the 3 s deadline
    assert httpx.get(f"{serve.url}/v1/methods", headers=A).status_code == 200  # their slots are free
    print(
        f"\n1000 trickling bodies: /healthz at most {1e3 * max(latencies):.0f} ms; {cut} cut off with 408; other routes {others}"
    )


def test_the_key_is_checked_before_a_body_is_read(serve):
    with socket.create_connection(("127.0.0.1", serve.port)) as s:
        s.sendall(b"POST /v1/meshes?format=obj HTTP/1.1\r\nHost: x\r\nContent-Length: 100000000\r\n\r\n")
        s.settimeout(5)
        answer = s.recv(300)
    assert answer.startswith(b"HTTP/1.1 401"), answer


def test_two_hundred_concurrent_refilters_are_served_or_shed(serve):
    with httpx.Client(base_url=serve.url, timeout=60) as api:
        mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}, headers=A).json()[
            "id"
        ]
        dec = api.post(
            "/v1/decompositions", json={"mesh_id": mesh_id, "method": "m1", "params": {"steps": 8}}, headers=A
        ).json()
        deadline = time.monotonic() + 60
        while api.get(f"/v1/decompositions/{dec['id']}", headers=A).json()["status"] != "finished":
            assert time.monotonic() < deadline
            time.sleep(0.2)
    statuses, latencies = [], []

    async def flood() -> None:
        limits = httpx.Limits(max_connections=250, max_keepalive_connections=250)
        async with httpx.AsyncClient(base_url=serve.url, timeout=60, limits=limits) as client:

            async def one(i: int) -> None:
                answer = await client.post(
                    f"/v1/decompositions/{dec['id']}/filter?format=obj",
                    json={"gains": [1 + i % 3] * 7},
                    headers=A,
                )
                statuses.append((answer.status_code, answer.headers.get("retry-after")))

            await asyncio.gather(*(one(i) for i in range(200)))

    def probe() -> None:
        with httpx.Client(base_url=serve.url, timeout=10) as client:
            while len(statuses) < 200:
                t = time.perf_counter()
                assert client.get("/healthz").status_code == 200
                latencies.append(time.perf_counter() - t)
                time.sleep(0.02)

    prober = threading.Thread(target=probe)
    prober.start()
    asyncio.run(flood())
    prober.join()
    served = sum(s == 200 for s, _ in statuses)
    shed = sum(s == 503 and r == "1" for s, r in statuses)
    assert served + shed == 200 and served > 0, statuses
    assert max(latencies) < 1.0, latencies
    print(
        f"\n200 concurrent re-filters: {served} served, {shed} shed with 503; /healthz at most {1e3 * max(latencies):.0f} ms"
    )


def test_sixty_concurrent_reads_of_a_thousand_item_batch_leave_the_api_answering(serve):
    """Each GET of a 1,000-item batch reads every item's state: 60 at once are bounded as heavy
    requests (served as cores allow, the rest waiting or shed with 503), and a light request
    beside them (GET /v1/formats) answers within a second."""
    cubes = [CUBE_V * (1 + i / 100) for i in range(100)]
    with httpx.Client(base_url=serve.url, timeout=60) as api:
        mesh_ids = [
            api.post(
                "/v1/meshes", files={"file": ("cube.obj", polygon_file("obj", V, CUBE_QUADS))}, headers=A
            ).json()["id"]
            for V in cubes
        ]
        batch = api.post(
            "/v1/batches",
            json={"mesh_ids": mesh_ids * 10, "method": "m1", "params": {"steps": 4}},
            headers=A,
        )
        assert batch.status_code == 202, batch.text
        batch_id = batch.json()["id"]
        assert batch.json()["total"] == 1000
    statuses, latencies = [], []

    async def flood() -> None:
        limits = httpx.Limits(max_connections=100, max_keepalive_connections=100)
        async with httpx.AsyncClient(base_url=serve.url, timeout=120, limits=limits) as client:

            async def one() -> None:
                answer = await client.get(f"/v1/batches/{batch_id}", headers=A)
                statuses.append(answer.status_code)
                if answer.status_code == 200:
                    assert len(answer.json()["items"]) == 1000

            await asyncio.gather(*(one() for _ in range(60)))

    def probe() -> None:
        with httpx.Client(base_url=serve.url, timeout=10, headers=A) as client:
            while len(statuses) < 60:
                t = time.perf_counter()
                assert client.get("/v1/formats").status_code == 200
                latencies.append(time.perf_counter() - t)
                time.sleep(0.02)

    before = api_rss_mb(serve)
    prober = threading.Thread(target=probe)
    prober.start()
    started = time.monotonic()
    asyncio.run(flood())
    seconds = time.monotonic() - started
    prober.join()
    assert set(statuses) <= {200, 503} and statuses.count(200) > 0, statuses
    # an event loop held by the reads would hold a probe for most of the flood; beside the suite's
    # other worker on a slow hour one probe took 1.02 s, the next four 0.08 to 0.36 s (the flood
    # alone then: 2.0 s, its slowest probe 0.23 s), so the slowest is bounded by 1 s or 0.4 of it
    assert max(latencies) < max(1.0, 0.4 * seconds), (seconds, sorted(latencies)[-5:])
    with httpx.Client(base_url=serve.url, timeout=60, headers=A) as api:
        page = api.get(f"/v1/batches/{batch_id}", params={"offset": 990, "limit": 20}).json()
        assert page["total"] == 1000 and page["offset"] == 990 and len(page["items"]) == 10
    print(
        f"\n60 concurrent GETs of a 1,000-item batch: {statuses.count(200)} served, {statuses.count(503)} shed "
        f"in {seconds:.1f} s; /v1/formats at most {1e3 * max(latencies):.0f} ms; API {before:.0f} -> "
        f"{api_rss_mb(serve):.0f} MB"
    )


def test_json_refilters_of_a_large_mesh_leave_readiness_true(serve):
    """Three rounds of 40 concurrent JSON re-filters of a 41k-vertex mesh (the JSON writer held
    the interpreter for a whole ``json.dumps``, and ``/readyz``'s 0.8 s Redis deadline turned the
    stall into a false 503): every probe answers 200."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=6)
    data = sphere.export(file_type="ply")
    with httpx.Client(base_url=serve.url, timeout=120) as api:
        mesh_id = api.post("/v1/meshes", files={"file": ("sphere.ply", data)}, headers=A).json()["id"]
        dec = api.post(
            "/v1/decompositions", json={"mesh_id": mesh_id, "method": "m1", "params": {"steps": 4}}, headers=A
        ).json()
        deadline = time.monotonic() + 120
        while api.get(f"/v1/decompositions/{dec['id']}", headers=A).json()["status"] != "finished":
            assert time.monotonic() < deadline
            time.sleep(0.2)
    statuses, probes = [], []
    done = threading.Event()

    async def flood() -> None:
        async with httpx.AsyncClient(base_url=serve.url, timeout=120) as client:

            async def one(i: int) -> None:
                answer = await client.post(
                    f"/v1/decompositions/{dec['id']}/filter?format=json",
                    json={"transfer": {"kind": "piecewise", "points": [[0.0, 1 + i % 3]]}},
                    headers=A,
                )
                statuses.append(answer.status_code)

            for _ in range(3):
                await asyncio.gather(*(one(i) for i in range(40)))

    def probe() -> None:
        with httpx.Client(base_url=serve.url, timeout=10) as client:
            while not done.is_set():
                t = time.perf_counter()
                probes.append((client.get("/readyz").status_code, time.perf_counter() - t))
                time.sleep(0.05)

    prober = threading.Thread(target=probe)
    prober.start()
    try:
        asyncio.run(flood())
    finally:
        done.set()
        prober.join()
    assert set(statuses) <= {200, 503} and statuses.count(200) > 0, statuses
    assert [status for status, _ in probes if status != 200] == [], probes
    print(
        f"\n120 JSON re-filters of {len(sphere.vertices):,} vertices ({statuses.count(200)} served, "
        f"{statuses.count(503)} shed): {len(probes)} /readyz probes all 200, the slowest "
        f"{1e3 * max(t for _, t in probes):.0f} ms"
    )


def test_a_zipped_obj_past_the_in_memory_size_is_read(serve):
    """Was a 500: the zip read in the API, past the 8 MB the upload is held in memory. The OBJ
    is a 41k-vertex ball and 6 MB of comments: a 164k-vertex ball of the same size took 1.7 s of
    the 4 s read deadline on a quiet machine and over 4 s on a slow one."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=6)
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in sphere.vertices] + ["vt 0 0", "usemtl skin"]
    lines += [f"f {a + 1}/1 {b + 1}/1 {c + 1}/1" for a, b, c in sphere.faces]
    lines += ["# padding padding padding padding padding padding padding"] * 110_000
    obj = ("mtllib ball.mtl\n" + "\n".join(lines) + "\n").encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr("ball/ball.obj", obj)
        archive.writestr("ball/ball.mtl", b"newmtl skin\nKd 0.8 0.6 0.5\n")
    data = buffer.getvalue()
    assert len(data) > 8 << 20
    answer = upload(serve.url, data, "ball.zip", A)
    assert answer.status_code in (200, 201), answer.text
    assert answer.json()["vertices"] == len(sphere.vertices) and answer.json()["report"]["asset"]["kept"]


def test_a_zip_member_lying_about_its_size_costs_neither_reader_nor_api(serve):
    """A 1 MB zip whose OBJ declares the cube's size and carries a gigabyte more in its stream:
    unpacked no further than declared, at upload and at every re-filter of the kept zip; and
    the readers import nothing from the folder serve runs in (a module planted there)."""
    from tests.samples import lying_zip

    cube = polygon_file("obj", CUBE_V, CUBE_QUADS.tolist()).replace(b"\nf ", b"\nvt 0 0\nf ", 1)
    bomb = lying_zip("cube.obj", cube, 1 << 30)
    padded = io.BytesIO()
    with zipfile.ZipFile(padded, "w") as archive:  # an image, so that the readers' image plugins load
        archive.writestr("cube.obj", cube)
        archive.writestr("tex.png", png_of(8, 8))
    before = api_rss_mb(serve)
    peak = [before]
    ids = {}
    for name, data in (("bomb.zip", bomb), ("textured.zip", padded.getvalue())):
        answer = upload(serve.url, data, name, A)
        assert answer.status_code in (200, 201) and answer.json()["report"]["asset"]["kept"], answer.text
        ids[name] = answer.json()["id"]
        peak[0] = max(peak[0], api_rss_mb(serve))
    with httpx.Client(base_url=serve.url, timeout=60) as api:
        request = {"mesh_id": ids["bomb.zip"], "method": "m1", "params": {"steps": 4}}
        dec = api.post("/v1/decompositions", json=request, headers=A).json()
        deadline = time.monotonic() + 60
        while api.get(f"/v1/decompositions/{dec['id']}", headers=A).json()["status"] != "finished":
            assert time.monotonic() < deadline
            time.sleep(0.2)
        for _ in range(3):
            out = api.post(f"/v1/decompositions/{dec['id']}/filter", json={"gains": [0.5] * 3}, headers=A)
            assert out.status_code == 200 and out.headers["x-asset"] == "kept"
            peak[0] = max(peak[0], api_rss_mb(serve))
    assert peak[0] < before + 150, (before, peak)
    assert not (serve.root / "planted-code-ran").exists()
    print(
        f"\na 1 MB zip hiding 1 GB behind its declared size, kept, re-filtered 3 times: the API at most {peak[0] - before:.0f} MB above {before:.0f}"
    )


def png_of(width: int, height: int) -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.new("RGB", (width, height)).save(out, "PNG")
    return out.getvalue()


def test_multipart_bodies_of_many_parts_or_cut_off_midway_hold_nothing(serve):
    many = (
        b"".join(b'--B\r\nContent-Disposition: form-data; name="f%d"\r\n\r\nx\r\n' % i for i in range(1000))
        + b"--B--\r\n"
    )
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        answer = api.post(
            "/v1/meshes", content=many, headers={**A, "content-type": "multipart/form-data; boundary=B"}
        )
    assert answer.status_code == 400 and "more than 16 parts" in answer.json()["detail"], answer.text
    # 20 uploads hung up in the middle of their file part, past the 8 MB kept in memory
    head = b'--B\r\nContent-Disposition: form-data; name="file"; filename="big.obj"\r\n\r\n'
    for _ in range(20):
        with socket.create_connection(("127.0.0.1", serve.port)) as s:
            s.sendall(
                b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nAuthorization: "
                + A["Authorization"].encode()
                + b"\r\nContent-Type: multipart/form-data; boundary=B\r\nContent-Length: 50000000\r\n\r\n"
                + head
                + b"v 0 0 0\n" * (9 << 17)
            )
    deadline = time.monotonic() + 5
    left = None
    while time.monotonic() < deadline:
        left = [p.name for p in serve.temp.iterdir() if p.name not in ("secret.bin", "tmp.bin")]
        if not left:
            break
        time.sleep(0.2)
    assert not left, left


def finished_decomposition(api: httpx.Client, key: dict, mesh_id: str, method: str = "m1", **params) -> str:
    answer = api.post(
        "/v1/decompositions",
        json={"mesh_id": mesh_id, "method": method, "params": params or {"steps": 4}},
        headers=key,
    )
    assert answer.status_code in (200, 202), answer.text
    deadline = time.monotonic() + 120
    while (
        status := api.get(f"/v1/decompositions/{answer.json()['id']}", headers=key).json()["status"]
    ) != "finished":
        assert status in ("queued", "running") and time.monotonic() < deadline, status
        time.sleep(0.2)
    return answer.json()["id"]


def test_a_float32_copy_of_a_far_scan_is_its_own_mesh(serve):
    """Tenant A's scan 6.4e6 units out (40 across) and tenant B's float32-rounded copy of it (up
    to 0.25 apart there): two ids, each downloaded and re-filtered as its own tenant uploaded it."""
    import shapespectra as ss
    from tests.service.test_tenancy import exact_obj

    cow = ss.load_mesh(COW)
    scan = cow.vertices * (40 / np.ptp(cow.vertices)) + [6.4e6 + 0.123, 3.1e6 + 0.456, 0.789]
    copy = scan.astype(np.float32).astype(np.float64)
    size = np.linalg.norm(np.ptp(scan, axis=0))
    first = upload(serve.url, exact_obj(scan, cow.faces), "scan.obj", A)
    second = upload(serve.url, exact_obj(copy, cow.faces), "copy.obj", B)
    assert first.status_code == second.status_code == 201 and first.json()["id"] != second.json()["id"]
    errors = []
    with httpx.Client(base_url=serve.url, timeout=60) as api:
        for key, mesh_id, want in ((A, first.json()["id"], scan), (B, second.json()["id"], copy)):
            got = ss.load_mesh(
                api.get(f"/v1/meshes/{mesh_id}/file?format=obj", headers=key).content, format="obj"
            )
            dec_id = finished_decomposition(api, key, mesh_id)
            allpass = api.post(
                f"/v1/decompositions/{dec_id}/filter?format=json",
                json={"transfer": {"kind": "piecewise", "points": [[0.0, 1.0]]}},
                headers=key,
            ).json()["vertices"]
            errors += [
                np.abs(got.vertices - want).max() / size,
                np.abs(np.asarray(allpass) - want).max() / size,
            ]
    assert max(errors) < 1e-6, errors
    print(
        f"\nthe float32 pair: two meshes; downloads and all-pass re-filters within {max(errors):.1e} of the size"
    )


def test_nothing_under_data_dir_is_open_to_others(serve):
    with httpx.Client(base_url=serve.url, timeout=60) as api:  # something written first
        api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}, headers=A)
    time.sleep(1.5)  # (the append-only files' fsync)
    open_ones = []
    for path in [serve.data_dir, *serve.data_dir.rglob("*")]:
        mode = path.lstat().st_mode
        if mode & 0o077 and not path.is_symlink():
            open_ones.append(f"{path.relative_to(serve.data_dir.parent)} {oct(mode & 0o777)}")
    assert open_ones == [], open_ones
    assert any(p.suffix == ".aof" or "appendonly" in p.name for p in serve.data_dir.rglob("*"))


def test_every_limit_is_a_422_naming_its_parameter_and_the_connection_stays_open(serve):
    """ntv at every advertised maximum, and at every minimum, on the cow: a 202 or a 422 naming a
    parameter (past MAX_JOB_SECONDS it was a 500, a KeyError, and the 500 reset the kept-alive
    connection); ntv's ``tol`` at its bounds, an empty filter, a negative gain: each answered,
    on the same connection. (Every method's every parameter: tests/service/test_limits.py.)"""
    answers = []
    with httpx.Client(base_url=serve.url, timeout=60, headers=A) as api:
        mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}).json()["id"]
        ntv = api.get("/v1/methods").json()["ntv"]["params"]
        for bound in ("maximum", "minimum"):
            params = {name: schema[bound] for name, schema in ntv.items() if bound in schema}
            answer = api.post(
                "/v1/decompositions", json={"mesh_id": mesh_id, "method": "ntv", "params": params}
            )
            answers.append((bound, answer.status_code, answer.text[:160]))
            assert answer.status_code in (202, 422), answer.text
            if answer.status_code == 422:  # a validation error's location, or a limit's "name: ..."
                detail = answer.json()["detail"]
                named = detail.split(":")[0] if isinstance(detail, str) else detail[0]["loc"][-1]
                assert named in ntv, answer.text
            else:
                api.delete(f"/v1/decompositions/{answer.json()['id']}")
        for tol in (ntv["tol"].get("minimum", 0), ntv["tol"].get("maximum", 1), 1):
            answer = api.post(
                "/v1/decompositions",
                json={
                    "mesh_id": mesh_id,
                    "method": "ntv",
                    "params": {"tol": tol, "iterations": 10, "components": 4},
                },
            )
            assert answer.status_code in (200, 202, 422), answer.text
        dec_id = finished_decomposition(api, A, mesh_id)
        empty = api.post(f"/v1/decompositions/{dec_id}/filter", json={})
        assert empty.status_code == 422 and "gains" in empty.text and "transfer" in empty.text
        bands = len(api.get(f"/v1/decompositions/{dec_id}").json()["bands"])
        negative = api.post(
            f"/v1/decompositions/{dec_id}/filter", json={"gains": [-1.0] + [1.0] * (bands - 1)}
        )
        assert negative.status_code == 200 and "the gain -1" in negative.headers["x-filter-notes"]
        assert api.get("/v1/formats").status_code == 200  # the same connection, still open
    print(f"\nntv at its advertised bounds: {answers}; every answer on one connection")


def test_the_page_and_the_counters_are_guarded(serve):
    with httpx.Client(base_url=serve.url, timeout=30) as api:
        page = api.get("/")
        policy = page.headers["content-security-policy"]
        assert "frame-ancestors 'none'" in policy and "'unsafe-inline'" not in policy
        for answer in (
            page,
            api.get("/app.js"),
            api.get("/v1/methods"),  # 401: no key
            api.get("/v1/methods", headers=A),
            api.get("/healthz"),
            api.head(f"/v1/meshes/{'0' * 64}", headers=A),  # 404
        ):
            assert answer.headers["x-content-type-options"] == "nosniff", answer.request.url
        assert api.get("/metrics").status_code == 401
        assert api.get("/metrics", headers=A).status_code == 200
        mesh_id = api.post("/v1/meshes", files={"file": ("cow.obj", COW.read_bytes())}, headers=A).json()[
            "id"
        ]
        got, head = (
            api.get(f"/v1/meshes/{mesh_id}/file?format=ply", headers=A),
            api.head(f"/v1/meshes/{mesh_id}/file?format=ply", headers=A),
        )
        assert (
            head.status_code == 200
            and head.content == b""
            and head.headers["content-length"] == str(len(got.content))
        )


def test_face_heavy_uploads_are_refused_by_their_faces_a_vertex(serve):
    """Every triangle among 128 vertices (341,376 faces, 4 MB of PLY: 270 MB of ntv bands were
    stored, and the service peaked at 6.4 GB) and among 40 (9,880 faces: ntv ran 137 times its
    estimate): each a 422 at upload, naming MAX_FACES_PER_VERTEX."""
    from tests.shapespectra.test_intake import face_heavy_ply

    peak, answers = 0.0, []
    for vertices in (128, 40):
        data = face_heavy_ply(vertices)
        started = time.monotonic()
        answer = upload(serve.url, data, "heavy.ply", A)
        answers.append((vertices, len(data), answer.status_code, time.monotonic() - started))
        assert answer.status_code == 422 and "MAX_FACES_PER_VERTEX" in answer.json()["detail"], answer.text
        peak = max(peak, rss_mb(serve.proc.pid, *descendants(serve.proc.pid)))
    assert peak < 3000
    print(
        "\nface-heavy uploads: "
        + "; ".join(
            f"{v} vertices ({size / 1e6:.1f} MB): {status} in {s:.2f} s" for v, size, status, s in answers
        )
        + f"; serve and its children at most {peak:.0f} MB"
    )

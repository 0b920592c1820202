"""Prometheus metrics: request latency, jobs by state, cache hits, upload readers.

One API process keeps its metrics in memory. Under ``shapespectra serve --api-processes N`` each
process writes them to files in ``PROMETHEUS_MULTIPROC_DIR`` (prometheus_client's multiprocess
mode, set by serve) and ``/metrics``, whichever process answers it, sums them all.
"""

from __future__ import annotations

import os

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.multiprocess import MultiProcessCollector

MULTIPROCESS_DIR = "PROMETHEUS_MULTIPROC_DIR"


class Metrics:
    def __init__(self):
        self.registry = CollectorRegistry()
        self.latency = Histogram(
            "shapespectra_request_seconds",
            "HTTP request latency",
            ["method", "route", "status"],
            registry=self.registry,
            buckets=(0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10),
        )
        self.jobs = Gauge(
            "shapespectra_jobs",
            "decomposition jobs by state",
            ["state"],
            registry=self.registry,
            multiprocess_mode="mostrecent",  # read from Redis: every process sees the same counts
        )
        self.cache = Counter(
            "shapespectra_cache_total", "cache lookups", ["cache", "result"], registry=self.registry
        )
        self.readers = Gauge(
            "shapespectra_intake_readers",
            "upload reader processes by state (idle, busy)",
            ["state"],
            registry=self.registry,
            multiprocess_mode="livesum",  # each API process has readers of its own
        )
        self.readers_replaced = Gauge(
            "shapespectra_intake_readers_replaced",
            "upload readers killed or lost and started again since their API process started",
            registry=self.registry,
            multiprocess_mode="livesum",
        )

    def render(self, job_counts: dict[str, int], reader_counts: dict[str, int]) -> bytes:
        for state, count in job_counts.items():
            self.jobs.labels(state).set(count)
        for state, count in reader_counts.items():
            if state == "replaced":
                self.readers_replaced.set(count)
            else:
                self.readers.labels(state).set(count)
        shared = os.environ.get(MULTIPROCESS_DIR)
        if not shared:
            return generate_latest(self.registry)
        every_process = CollectorRegistry()
        MultiProcessCollector(every_process, shared)
        return generate_latest(every_process)

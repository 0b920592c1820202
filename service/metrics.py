"""Prometheus metrics of one API process: request latency, jobs by state, cache hits."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest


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
            "shapespectra_jobs", "decomposition jobs by state", ["state"], registry=self.registry
        )
        self.cache = Counter(
            "shapespectra_cache_total", "cache lookups", ["cache", "result"], registry=self.registry
        )

    def render(self, job_counts: dict[str, int]) -> bytes:
        for state, count in job_counts.items():
            self.jobs.labels(state).set(count)
        return generate_latest(self.registry)

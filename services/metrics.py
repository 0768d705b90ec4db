"""Prometheus metrics of the coordinator (one registry per process)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Histogram

REGISTRY = CollectorRegistry()
REQUESTS = Counter("morphid_http_requests_total", "HTTP requests", ["method", "route", "status"], registry=REGISTRY)
LATENCY = Histogram("morphid_http_request_seconds", "HTTP request latency", ["method", "route"], registry=REGISTRY)
JOBS_SUBMITTED = Counter("morphid_jobs_submitted_total", "jobs accepted", ["kind"], registry=REGISTRY)
PREDICTIONS = Counter(
    "morphid_predictions_total", "predict and verify calls served", ["kind", "model"], registry=REGISTRY
)
PREDICT_SECONDS = Histogram("morphid_predict_seconds", "predict and verify latency", ["kind"], registry=REGISTRY)

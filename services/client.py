"""A small HTTP client of the coordinator, used by `morphid jobs ...` and the demo."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import httpx
import numpy as np
from morphid.schemas.jobs import JobState
from morphid.schemas.recording_arrow import ARROW_STREAM, trials_to_arrow


class ApiError(Exception):
    """The server refused a request; the message carries its status and explanation."""


def _detail(response: httpx.Response) -> str:
    try:
        detail = response.json().get("detail", response.text)
    except ValueError:
        detail = response.text
    if isinstance(detail, list):
        detail = "; ".join(f"{'.'.join(map(str, d.get('loc', [])[1:])) or 'body'}: {d.get('msg')}" for d in detail)
    return f"HTTP {response.status_code}: {detail}"


class Client:
    def __init__(self, url: str, token: str | None = None, timeout_s: float = 30.0) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s)

    def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        try:
            response = self._http.request(method, path, **kwargs)
        except httpx.TransportError as e:
            raise ApiError(f"cannot reach {self._http.base_url}: {e}") from None
        if response.status_code >= 400:
            raise ApiError(_detail(response))
        return response

    def _call(self, method: str, path: str, **kwargs: Any) -> Any:
        return self._request(method, path, **kwargs).json()

    def download(self, path: str, timeout_s: float = 120.0) -> bytes:
        return self._request("GET", path, timeout=timeout_s).content

    def submit(self, spec: dict[str, Any], idempotency_key: str | None = None) -> dict[str, Any]:
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        return self._call("POST", "/v1/jobs", json=spec, headers=headers)

    def job(self, job_id: str) -> dict[str, Any]:
        return self._call("GET", f"/v1/jobs/{job_id}")

    def jobs(self, state: str | None = None, limit: int = 50, cursor: str | None = None) -> dict[str, Any]:
        params = {k: v for k, v in {"state": state, "limit": limit, "cursor": cursor}.items() if v is not None}
        return self._call("GET", "/v1/jobs", params=params)

    def cancel(self, job_id: str) -> dict[str, Any]:
        return self._call("POST", f"/v1/jobs/{job_id}/cancel")

    def retry(self, job_id: str) -> dict[str, Any]:
        return self._call("POST", f"/v1/jobs/{job_id}/retry")

    def get(self, path: str) -> Any:
        return self._call("GET", path)

    def post(self, path: str, body: Any) -> Any:
        return self._call("POST", path, json=body)

    def predict(self, model: str, trials: Mapping[str, np.ndarray], **options: Any) -> dict[str, Any]:
        """The predict endpoint's answer for trials given as (K, rows, width) arrays, sent as an
        Arrow stream (a fraction of the JSON's bytes and parsing), the options as query parameters."""
        return self._call(
            "POST",
            f"/v1/models/{model}/predict",
            content=trials_to_arrow(trials),
            headers={"Content-Type": ARROW_STREAM},
            params={k: v for k, v in options.items() if v is not None},
        )

    def wait(
        self,
        job_id: str,
        on_update: Callable[[dict[str, Any]], None] | None = None,
        poll_s: float = 1.0,
        timeout_s: float | None = None,
    ) -> dict[str, Any]:
        """Poll until the job ends; returns its final view."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            job = self.job(job_id)
            if on_update is not None:
                on_update(job)
            if JobState(job["state"]).finished:
                return job
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {job['state']} after {timeout_s} s")
            time.sleep(poll_s)

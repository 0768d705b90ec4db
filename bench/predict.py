"""Predict over HTTP, with a JSON and with an Arrow body, against the predictor in-process.

    .venv/bin/python bench/predict.py [--home HOME --model NAME --dataset DIR] [--requests 200]

Without --home, it first makes a small registry: 6 robots babbled with the default
10 x 10 protocol (160-sub-step windows) and OM (H = 64) trained for 2 epochs, which is
enough to time serving. In-process is the endpoint's own predict() on the cached model,
called one request after another, without HTTP or parsing, with the server's torch
threads (the reference) and, for one round, torch's default; its own p50 / p99 show what
the machine alone does to latency. Over HTTP each body is
encoded once, so the client's cost is the HTTP exchange alone; concurrency 1 gives the
latency (p50, p99), concurrency 8 the throughput. The load generator is aiohttp: on the
same 2 cores, httpx's own CPU per request halved the throughput measured (about 155
against 275 requests/s of one-trial Arrow bodies, side by side). The Arrow body is timed again on a
server that gives every request its own forward pass (MORPHID_PREDICT_BATCH_WINDOWS=1),
which is what batching concurrent requests saves.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import tempfile
import time
from pathlib import Path

import aiohttp
import numpy as np
import orjson
import ray
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.predict import PredictRequest
from morphid.schemas.recording_arrow import ARROW_STREAM, trials_from_arrow, trials_to_arrow
from morphid.services.api.recording_body import json_body
from morphid.services.prediction import ModelCache, predict, recording_features, trials_features
from morphid.services.recordings import recording_json, robot_trials
from morphid.services.settings import Settings
from morphid.trainer.config import TrainConfig
from morphid.trainer.dataset import Dataset
from morphid.trainer.registry import ModelRegistry

from bench.latency import percentiles_ms
from tests.server import Server

WARMUP_REQUESTS = 20
CONCURRENCY = 8  # the throughput target's
TRIAL_COUNTS = (1, 10)  # trials per request
ROUNDS = 5  # every path is timed in turn, round after round, so that a change in the machine's load hits them all


def make_registry(home: Path) -> tuple[str, Path]:
    from morphid.trainer.training import run_training
    from morphid.workers.generate import run_generation

    root = home / "datasets" / "bench"
    run_generation(GenerateSpec(robots=6, seed=3, shard_size=3), str(root), "bench")
    run_training(
        TrainConfig(dataset=str(root), registry=str(home / "models"), name="bench-om", epochs=2, patience=None)
    )
    return "bench-om", root


def in_process(cache: ModelCache, model: str, body: dict, requests: int, threads: int) -> list[float]:
    """Seconds of each predict() called back to back on `threads` torch threads."""
    registered, predictor = cache.get(model)
    request = PredictRequest(**body)
    torch.set_num_threads(threads)
    predict(registered, predictor, request)
    latencies = []
    for _ in range(requests):
        start = time.perf_counter()
        predict(registered, predictor, request)
        latencies.append(time.perf_counter() - start)
    return latencies


def in_process_row(label: str, latencies: list[float], rate: float) -> str:
    p50, p99 = percentiles_ms(latencies)
    return f"| {label} | - | {p50:.1f} / {p99:.1f} ms ({p99 / p50:.1f}x) | {rate:.0f} req/s |"


async def over_http(
    http: aiohttp.ClientSession, model: str, content: bytes, content_type: str, requests: int, concurrency: int
) -> tuple[list[float], float]:
    """(latencies in s, requests per second) of `requests` requests, `concurrency` at a time."""
    latencies: list[float] = []
    left = requests

    async def worker() -> None:
        nonlocal left
        while left > 0:
            left -= 1
            start = time.perf_counter()
            async with http.post(
                f"/v1/models/{model}/predict", data=content, headers={"Content-Type": content_type}
            ) as response:
                response.raise_for_status()
                await response.read()
            latencies.append(time.perf_counter() - start)

    start = time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(concurrency)))
    return latencies, requests / (time.perf_counter() - start)


class HttpPath:
    """One way of asking a server, timed round after round."""

    def __init__(self, label: str, url: str, model: str, content: bytes, content_type: str) -> None:
        self.label, self.url, self.model, self.content, self.content_type = label, url, model, content, content_type
        self.alone: list[float] = []
        self.rates: list[float] = []

    async def round(self, requests: int) -> None:
        async with aiohttp.ClientSession(self.url, connector=aiohttp.TCPConnector(limit=CONCURRENCY)) as http:
            await over_http(http, self.model, self.content, self.content_type, WARMUP_REQUESTS, CONCURRENCY)
            self.alone += (await over_http(http, self.model, self.content, self.content_type, requests, 1))[0]
            self.rates.append(
                (await over_http(http, self.model, self.content, self.content_type, requests, CONCURRENCY))[1]
            )

    def row(self, reference: float) -> str:
        p50, p99 = percentiles_ms(self.alone)
        rate = statistics.median(self.rates)
        return (
            f"| {self.label} | {len(self.content) / 1e3:.0f} kB | {p50:.1f} / {p99:.1f} ms ({p99 / p50:.1f}x) | "
            f"{rate:.0f} req/s ({rate / reference:.2f}) |"
        )


def stage_costs(cache: ModelCache, model: str, trials: dict, repeats: int) -> None:
    """Median ms of each step a one-trial request costs the server, and of the forward pass
    alone and in a batch: where the time goes, and what batching can save."""
    import json

    _registered, predictor = cache.get(model)
    one = {name: array[:1] for name, array in trials.items()}
    raw, arrow = orjson.dumps(recording_json(one)), trials_to_arrow(one)
    request, features = (
        json_body(raw, PredictRequest),
        trials_features(trials_from_arrow(arrow, predictor.window), predictor),
    )
    steps = {
        "JSON body: json.loads + validation (FastAPI's own parsing)": lambda: PredictRequest.model_validate(
            json.loads(raw)
        ),
        "JSON body: orjson + validation (the endpoint's)": lambda: json_body(raw, PredictRequest),
        "JSON body: the validated lists to model inputs": lambda: recording_features(request, predictor),
        "Arrow body: read, check, model inputs": lambda: trials_features(
            trials_from_arrow(arrow, predictor.window), predictor
        ),
        "forward pass, 1 window": lambda: predictor.log_probs(features),
        "forward pass, 8 windows (per window)": lambda: predictor.log_probs(np.repeat(features, 8, axis=0)),
    }
    print("\n| step of a one-trial request | median ms |\n|---|---|")
    for label, step in steps.items():
        step()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            step()
            times.append(time.perf_counter() - start)
        print(f"| {label} | {statistics.median(times) * 1000 / (8 if '8 windows' in label else 1):.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--home", type=Path)
    parser.add_argument("--model")
    parser.add_argument("--dataset", type=Path)
    parser.add_argument(
        "--requests", type=int, default=200, help="timed requests per path, concurrency and trial count"
    )
    args = parser.parse_args()
    per_round = max(1, args.requests // ROUNDS)

    with tempfile.TemporaryDirectory() as tmp:
        home = args.home or Path(tmp)
        model, root = (args.model, args.dataset) if args.home else make_registry(home)
        dataset = Dataset.open(root)
        trials = robot_trials(dataset, dataset.robots().column("code")[0].as_py())
        cache = ModelCache(ModelRegistry(home / "models"))
        threads, default_threads = Settings().predict_threads, torch.get_num_threads()
        torch.set_num_threads(threads)
        stage_costs(cache, model, trials, args.requests)
        print(
            f"model {model}, windows of {trials['targets'].shape[1]} sub-steps, {per_round * ROUNDS} requests a path in "
            f"{ROUNDS} rounds; HTTP: p50 / p99 at concurrency 1, median throughput at concurrency {CONCURRENCY}"
        )
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)  # one Ray for both servers, started once
        shared = {"MORPHID_RAY_ADDRESS": ray.get_runtime_context().gcs_address}
        batched, alone = (
            Server(home, **shared).start(),
            Server(home, **shared, MORPHID_PREDICT_BATCH_WINDOWS="1").start(),
        )
        try:
            for count in TRIAL_COUNTS:
                shown = {
                    name: np.resize(array, (count, *array.shape[1:])) for name, array in trials.items()
                }  # repeated as needed
                body, arrow = recording_json(shown), trials_to_arrow(shown)
                paths = [
                    HttpPath("HTTP, JSON body", batched.url, model, orjson.dumps(body), "application/json"),
                    HttpPath("HTTP, Arrow body", batched.url, model, arrow, ARROW_STREAM),
                    HttpPath("HTTP, Arrow body, one forward pass a request", alone.url, model, arrow, ARROW_STREAM),
                ]
                local, rates = [], []
                default = in_process(cache, model, body, per_round, default_threads)
                for _ in range(ROUNDS):
                    latencies = in_process(cache, model, body, per_round, threads)
                    local += latencies
                    rates.append(len(latencies) / sum(latencies))
                    for path in paths:
                        asyncio.run(path.round(per_round))
                reference = statistics.median(rates)
                print(
                    f"\n{count} trial(s) a request\n\n| path | body | c=1 p50 / p99 | c={CONCURRENCY} throughput (of in-process) |\n|---|---|---|---|"
                )
                print(
                    in_process_row(
                        f"in-process, torch threads {threads}: the reference, back to back", local, reference
                    )
                )
                print(
                    in_process_row(
                        f"in-process, torch threads {default_threads} (torch's default), one round",
                        default,
                        len(default) / sum(default),
                    )
                )
                print("\n".join(path.row(reference) for path in paths))
        finally:
            batched.stop()
            alone.stop()
            ray.shutdown()


if __name__ == "__main__":
    main()

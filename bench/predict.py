"""Predict endpoint latency and throughput against calling the model in-process.

    .venv/bin/python bench/predict.py [--home HOME --model NAME --dataset DIR] [--requests 200]

Without --home, it first makes a small registry: 6 robots babbled with the default
10 x 10 protocol (160-sub-step windows) and OM (H = 64) trained for 2 epochs, which is
enough to time serving. In-process means the same predict() the endpoint runs, on the
same cached model, without HTTP and JSON.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.latency import percentiles_ms  # noqa: E402
from tests.server import Server  # noqa: E402

from morphid.schemas.generation import GenerateSpec  # noqa: E402
from morphid.schemas.predict import PredictRequest  # noqa: E402
from morphid.services.prediction import ModelCache, predict  # noqa: E402
from morphid.services.recordings import recording_json, robot_trials  # noqa: E402
from morphid.trainer.config import TrainConfig  # noqa: E402
from morphid.trainer.dataset import Dataset  # noqa: E402
from morphid.trainer.registry import ModelRegistry  # noqa: E402


def make_registry(home: Path) -> tuple[str, Path]:
    from morphid.trainer.training import run_training
    from morphid.workers.generate import run_generation

    root = home / "datasets" / "bench"
    run_generation(GenerateSpec(robots=6, seed=3, shard_size=3), str(root), "bench")
    run_training(TrainConfig(dataset=str(root), registry=str(home / "models"), name="bench-om", epochs=2, patience=None))
    return "bench-om", root


def in_process(cache: ModelCache, model: str, body: dict, requests: int) -> list[float]:
    registered, predictor = cache.get(model)
    request = PredictRequest(**body)
    latencies = []
    for _ in range(requests):
        start = time.perf_counter()
        predict(registered, predictor, request)
        latencies.append(time.perf_counter() - start)
    return latencies


async def over_http(url: str, model: str, body: dict, requests: int, concurrency: int) -> tuple[list[float], float]:
    latencies: list[float] = []
    queue = list(range(requests))

    async def worker(http: httpx.AsyncClient) -> None:
        while queue:
            queue.pop()
            start = time.perf_counter()
            response = await http.post(f"/v1/models/{model}/predict", json=body)
            response.raise_for_status()
            latencies.append(time.perf_counter() - start)

    async with httpx.AsyncClient(base_url=url, timeout=120) as http:
        await http.post(f"/v1/models/{model}/predict", json=body)  # load the model once
        start = time.perf_counter()
        await asyncio.gather(*(worker(http) for _ in range(concurrency)))
        return latencies, requests / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--home", type=Path)
    parser.add_argument("--model")
    parser.add_argument("--dataset", type=Path)
    parser.add_argument("--requests", type=int, default=200)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        home = args.home or Path(tmp)
        model, root = (args.model, args.dataset) if args.home else make_registry(home)
        dataset = Dataset.open(root)
        code = dataset.robots().column("code")[0].as_py()
        trials = robot_trials(dataset, code)
        bodies = {1: recording_json({k: v[:1] for k, v in trials.items()}), 10: recording_json({k: v[:10] for k, v in trials.items()})}
        cache = ModelCache(ModelRegistry(home / "models"))
        server = Server(home).start()
        try:
            print(f"model {model}, windows of {trials['targets'].shape[1]} sub-steps, {args.requests} requests each")
            for windows, body in bodies.items():
                local = in_process(cache, model, body, args.requests)
                p50, p99 = percentiles_ms(local)
                local_rate = len(local) / sum(local)
                print(f"{windows:>2} trial(s) in-process:          p50 {p50:7.1f} ms  p99 {p99:7.1f} ms  {local_rate:7.1f} req/s")
                for concurrency in (1, 8, 32):
                    remote, rate = asyncio.run(over_http(server.url, model, body, args.requests, concurrency))
                    p50, p99 = percentiles_ms(remote)
                    print(f"{windows:>2} trial(s) HTTP, concurrency {concurrency:>2}: p50 {p50:7.1f} ms  p99 {p99:7.1f} ms  "
                          f"{rate:7.1f} req/s  ({rate / local_rate:.2f} of in-process)")
        finally:
            server.stop()


if __name__ == "__main__":
    main()

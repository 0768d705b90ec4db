"""`morphid demo`: the whole pipeline on embedded defaults, start to finish.

It starts the coordinator in this process (local Ray, SQLite, a home folder), generates a
dataset through the REST API, trains OM through a train job, evaluates on the held-out
robots, asks the predict endpoint about held-out robots' raw recordings, prints what it
got and where the report, plots and renders are, and shuts the coordinator down.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import uvicorn

from morphid.services.app import create_app
from morphid.services.cli.jobs import wait_with_bar
from morphid.services.client import Client
from morphid.services.recordings import recording_json, robot_trials
from morphid.services.settings import Settings
from morphid.trainer.dataset import Dataset
from morphid.trainer.registry import ModelRegistry

SHOWN_ROBOTS = 8


class EmbeddedServer:
    """uvicorn serving the coordinator on a thread of this process."""

    def __init__(self, settings: Settings) -> None:
        config = uvicorn.Config(create_app(settings), host=settings.host, port=settings.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name="morphid-demo-server", daemon=True)
        self.url = f"http://{settings.host}:{settings.port}"

    def __enter__(self) -> EmbeddedServer:
        self.thread.start()
        deadline = time.monotonic() + 120
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the coordinator did not start")
            time.sleep(0.2)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=60)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _train(client: Client, dataset_id: str, epochs: int) -> dict:
    from tqdm import tqdm

    job = client.submit({"kind": "train", "dataset_id": dataset_id,
                         "training": {"architecture": "om", "name": "om-demo", "epochs": epochs}})
    with tqdm(total=epochs, unit="epoch", file=sys.stderr, desc="train") as bar:
        def update(view: dict) -> None:
            bar.update(view["progress"]["epochs_done"] - bar.n)

        return client.wait(job["id"], update)


def _print_metrics(metrics: dict) -> None:
    print("\nheld-out robots (all trials of a robot combined)  [chance: leg 1/30, joint 1/12]")
    print(f"  Leg-Acc {metrics['leg_acc']:.3f}   Leg-Acc (15, unordered) {metrics['leg_acc_unordered']:.3f}")
    print(f"  Jnt-Acc mean {metrics['jnt_acc_mean']:.3f}   Tot-Acc {metrics['tot_acc']:.3f}   "
          f"exact robot {metrics['exact_rate']:.3f}   Err-Dist mean {metrics['err_dist_mean_all']:.3f}")


def _predict_held_out(client: Client, dataset: Dataset, model: str, codes: list[str]) -> None:
    print(f"\npredict endpoint on {len(codes)} held-out robots' raw recordings")
    print(f"  {'true code':<42} {'predicted code':<42} values right  confidence")
    right = 0
    for code in codes:
        answer = client.post(f"/v1/models/{model}/predict", recording_json(robot_trials(dataset, code)))
        joints = sum(a == b for a, b in zip(code.split("_"), answer["code"].split("_")))
        right += answer["code"] == code
        print(f"  {code:<42} {answer['code']:<42} {joints:>2}/16        {answer['confidence']:.2g}")
    print(f"  whole robot right: {right}/{len(codes)}")


def run_demo(home: Path, robots: int, epochs: int, seed: int) -> None:
    home = home.resolve()
    settings = Settings(home=home, port=free_port(), api_token=None)
    with EmbeddedServer(settings) as server:
        client = Client(server.url)
        print(f"coordinator on {server.url}, home {home}")
        generate = client.submit({"kind": "generate", "robots": robots, "seed": seed, "shard_size": 8,
                                  "dataset_id": f"demo-{robots}-{seed}"}, idempotency_key=f"demo-generate-{robots}-{seed}")
        generate = wait_with_bar(client, generate)
        if generate["state"] != "succeeded":
            raise RuntimeError(f"generation {generate['state']}: {generate['error']}")
        result = generate["result"]
        print(f"dataset {result['dataset_id']}: {result['robots']} robots, {result['trials']} trials, "
              f"rejected {result['rejected']}, dropped for falls {result['dropped_for_falls']}")
        trained = _train(client, result["dataset_id"], epochs)
        if trained["state"] != "succeeded":
            raise RuntimeError(f"training {trained['state']}: {trained['error']}")
        model = ModelRegistry(settings.models_dir).get(trained["result"]["model"], trained["result"]["version"])
        _print_metrics(trained["result"]["metrics"])
        dataset = Dataset.open(settings.datasets_dir / result["dataset_id"])
        held_out = sorted(model.split().test)
        _predict_held_out(client, dataset, model.name, held_out[:SHOWN_ROBOTS])
        render = home / "demo" / "robot.png"
        render.parent.mkdir(parents=True, exist_ok=True)
        render.write_bytes(client.download(f"/v1/robots/{held_out[0]}/image.png"))
    print("\nwhere to look:")
    print(f"  report      {model.path / 'report.md'}")
    for png in sorted(model.path.glob("*.png")):
        print(f"  plot        {png}")
    print(f"  render      {render}")
    print(f"  dataset     {settings.datasets_dir / result['dataset_id']}")

"""`morphid demo`: the whole pipeline on embedded defaults, start to finish.

It starts the coordinator in this process (local Ray, SQLite, a home folder), generates a
dataset through the REST API, trains a classifier through a train job, evaluates it on
the held-out robots, asks the predict endpoint and the identify endpoint (no model) about
the same held-out robots' raw recordings, prints both side by side and where the report,
plots and renders are, and shuts the coordinator down.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import uvicorn
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.dataset_layout import DatasetLayout
from morphid.schemas.morphology import RobotCode
from morphid.schemas.noise import NoiseModel
from morphid.schemas.training import TrainingOptions
from morphid.schemas.world import Dynamics, SensorModel
from morphid.services.app import create_app
from morphid.services.client import Client
from morphid.services.console import progress_bar, wait_with_bar
from morphid.services.recordings import recording_json, robot_trials, stored_postures
from morphid.services.settings import Settings
from morphid.trainer.dataset import Dataset
from morphid.trainer.registry import ModelRegistry
from morphid.workers.babbling import babble_in_world
from morphid.workers.sim import PhysicsSession

SHOWN_ROBOTS = 8
DEMO_TRIALS = 2  # per robot: more robots for the same physics learn more (docs/results.md)
# The learning curve's best variant at its protocol (docs/results.md): the leg-set model
# (the mirror and the leg renaming built in), H = 512, the best epoch by validation accuracy.
DEMO_TRAINING = TrainingOptions(
    name="legs-demo",
    architecture="legs",
    learning_rate=1e-3,
    width=512,
    monitor="val_tot_acc",
    patience=15,
)
TABLE_LEGEND = """  right: how many of the code's 16 integers (4 legs x face and 3 joint codes) match the true code's
  conf.: the classifier's confidence, its probability that the whole code is right (the product of its 7
         heads' probabilities: near 0 says it is guessing, even where some values are right)
  certified: identify's answer fits the recording as the world model says the true code must, and its
             geometry rules out every other code by a wide margin
  s: identify's seconds for the robot"""
# The robot of a user: not the simulator's friction and motors, and a camera 90 ms late.
CHANGED_WORLD = Dynamics(ground_friction=0.6, foot_friction=0.6, motor_force=0.7, motor_speed=0.8)
CAMERA = NoiseModel.camera_and_encoders()
WORLDS = {
    "the simulator's world, camera noise": (Dynamics(), SensorModel(noise=CAMERA)),
    "friction x0.6, motors 70% force / 80% speed, camera 90 ms late": (
        CHANGED_WORLD,
        SensorModel(noise=CAMERA, pose_delay_s=0.09),
    ),
}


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
    options = TrainingOptions(**{**dict(DEMO_TRAINING), "epochs": epochs})
    job = client.submit(
        {"kind": "train", "dataset_id": dataset_id, "training": options.model_dump(mode="json", exclude_defaults=True)}
    )
    with progress_bar(epochs, "epochs", "train (starting Ray Train)") as bar:

        def update(view: dict) -> None:
            if view["progress"]["epochs_done"]:
                bar.set_description("train")
            bar.update(view["progress"]["epochs_done"] - bar.n)

        done = client.wait(job["id"], update)
        if (done.get("result") or {}).get("stopped") == "early_stopping":
            bar.set_description("train: stopped early")
        return done


def _print_metrics(result: dict) -> None:
    """Training robots beside held-out ones: how much the model learnt, and how much of it
    carries over to robots it never saw."""
    print(f"\n{result['stop_summary']}")
    print(f"per robot, its trials combined   [chance: Leg-Acc {1 / 30:.3f}, Jnt-Acc {1 / 12:.3f}]")
    print(
        f"  {'':<22} {'robots':>6} {'Leg-Acc':>8} {'Leg-Acc(15)':>11} {'Jnt-Acc':>8} {'Tot-Acc':>8} {'exact':>6} {'Err-Dist':>8}"
    )
    for label, m in (("training robots", result["train_metrics"]), ("held-out robots", result["metrics"])):
        print(
            f"  {label:<22} {m['count']:>6} {m['leg_acc']:>8.3f} {m['leg_acc_unordered']:>11.3f} {m['jnt_acc_mean']:>8.3f} "
            f"{m['tot_acc']:>8.3f} {m['exact_rate']:>6.3f} {m['err_dist_mean_all']:>8.3f}"
        )


def _values_right(code: str, answer: str) -> int:
    return sum(a == b for a, b in zip(code.split("_"), answer.split("_")))


def _compare_held_out(client: Client, dataset: Dataset, model: str, codes: list[str]) -> None:
    """The classifier (predict) and identify on the same raw recordings, side by side."""
    print(f"\n{len(codes)} held-out robots' raw recordings: the classifier ({model}) beside identify (no model)")
    print(
        f"  {'true code':<40} {'classifier':<40} {'right':>5} {'conf.':>7}  {'identify':<40} {'right':>5} {'certified':>9} {'s':>5}"
    )
    totals = {"classifier": 0, "identify": 0, "certified": 0}
    for code in codes:
        trials = robot_trials(dataset, code)
        predicted = client.predict(model, trials)
        found = client.post("/v1/identify", recording_json(trials))
        totals["classifier"] += predicted["code"] == code
        totals["identify"] += found["code"] == code
        totals["certified"] += found["certified"]
        print(
            f"  {code:<40} {predicted['code']:<40} {_values_right(code, predicted['code']):>2}/16 {predicted['confidence']:>7.1e}  "
            f"{found['code']:<40} {_values_right(code, found['code']):>2}/16 {'yes' if found['certified'] else 'no':>9} "
            f"{found['seconds']:>5.1f}"
        )
    print(
        f"  whole robot right: classifier {totals['classifier']}/{len(codes)}, identify {totals['identify']}/{len(codes)} "
        f"({totals['certified']} certified)"
    )
    print(TABLE_LEGEND)


def _changed_world(client: Client, dataset: Dataset, code: str, seed: int) -> None:
    """One held-out robot babbled in the simulator's world and in a user's (WORLDS), each
    identified as a user with a tracking camera would ask: its noise given, nothing else."""
    print(f"\nheld-out robot {code} babbled one trial in two worlds, identified with the camera noise given")
    print(f"  {'world':<64} {'identify':<40} {'right':>5} {'certified':>9} {'offset ms':>9} {'s':>5}")
    with PhysicsSession() as session:
        for name, (dynamics, sensors) in WORLDS.items():
            recording = babble_in_world(
                session,
                RobotCode.parse(code),
                stored_postures(dataset)[code],
                BabblingSettings(trials=1),
                seed,
                (0, 0),
                dynamics,
                sensors,
            )
            if recording.truth.dropped:
                print(f"  {name:<64} kept falling in this world")
                continue
            seen, truth = recording.observed[0], recording.truth.trials[0]
            body = recording_json(
                {
                    "targets": truth.targets[None],
                    "base_position": seen.base_position[None],
                    "base_orientation": seen.base_orientation[None],
                    "joint_positions": seen.joint_positions[None],
                }
            )
            found = client.post("/v1/identify", {**body, "noise": CAMERA.model_dump()})
            certified = "+".join(found["evidence"]) if found["certified"] else f"no ({found['stopped']})"
            print(
                f"  {name:<64} {found['code']:<40} {_values_right(code, found['code']):>2}/16 {certified:>9} "
                f"{1000 * found['time_offset_s']:>9.0f} {found['seconds']:>5.1f}"
            )


def run_demo(home: Path, robots: int, epochs: int, seed: int) -> None:
    home = home.resolve()
    settings = Settings(home=home, port=free_port(), api_token=None)
    with EmbeddedServer(settings) as server:
        client = Client(server.url)
        print(f"coordinator on {server.url}, home {home}")
        dataset_id = f"demo-{robots}-{seed}"
        if DatasetLayout.at(settings.datasets_dir / dataset_id).is_committed():
            print(
                f"reusing dataset {dataset_id} from an earlier demo run (delete {settings.datasets_dir / dataset_id} to make it anew)"
            )
        generate = client.submit(
            {
                "kind": "generate",
                "robots": robots,
                "seed": seed,
                "shard_size": 8,
                "dataset_id": dataset_id,
                "babbling": {"trials": DEMO_TRIALS},
            },
            idempotency_key=f"demo-generate-{robots}-{seed}",
        )
        generate = wait_with_bar(client, generate)
        if generate["state"] != "succeeded":
            raise RuntimeError(f"generation {generate['state']}: {generate['error']}")
        result = generate["result"]
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(result["rejected"].items())) or "none"
        print(
            f"dataset {result['dataset_id']}: {result['robots']} robots, {result['trials']} trials; "
            f"rejected: {rejected}; dropped for falls: {result['dropped_for_falls']}"
        )
        trained = _train(client, result["dataset_id"], epochs)
        if trained["state"] != "succeeded":
            raise RuntimeError(f"training {trained['state']}: {trained['error']}")
        model = ModelRegistry(settings.models_dir).get(trained["result"]["model"], trained["result"]["version"])
        _print_metrics(trained["result"])
        dataset = Dataset.open(settings.datasets_dir / result["dataset_id"])
        held_out = sorted(model.split().test)
        _compare_held_out(client, dataset, model.name, held_out[:SHOWN_ROBOTS])
        _changed_world(client, dataset, held_out[0], seed)
        render = home / "demo" / "robot.png"
        render.parent.mkdir(parents=True, exist_ok=True)
        render.write_bytes(client.download(f"/v1/robots/{held_out[0]}/image.png"))
    print("\nwhere to look:")
    print(f"  report      {model.path / 'report.md'}")
    for png in sorted(model.path.glob("*.png")):
        print(f"  plot        {png}")
    print(f"  render      {render}")
    print(f"  dataset     {settings.datasets_dir / result['dataset_id']}")

"""The CLI as a newcomer meets it: help texts, train's flags made from the training
options, and progress written to a log."""

import argparse
import io
import subprocess
import sys
from pathlib import Path

import pytest
from morphid.schemas.training import TrainingOptions
from morphid.schemas.world import SensorModel
from morphid.services import console
from morphid.services.cli import build_parser, main
from morphid.services.cli.demo import DEMO_MINUTES
from morphid.services.cli.option_flags import NONE_WORD, flag_name, set_options
from pydantic import BaseModel

from tests.server import MORPHID

REPO = Path(__file__).resolve().parents[1]


def _commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ("morphid",)):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _commands(sub, (*path, name))


def test_every_argument_of_every_command_has_a_help_text():
    missing = [
        (" ".join(path), action.dest)
        for path, parser in _commands(build_parser())
        for action in parser._actions
        if not action.help and not isinstance(action, (argparse._HelpAction, argparse._SubParsersAction))
    ]
    assert missing == []


def _help(capsys, *command: str) -> str:
    try:
        main([*command, "--help"])
    except SystemExit as e:
        assert e.code == 0
    return " ".join(capsys.readouterr().out.split())  # one line: argparse wraps where it likes


def test_help_names_formats_defaults_and_environment(capsys, monkeypatch):
    monkeypatch.setenv("MORPHID_API_TOKEN", "s3cret-token")
    render = _help(capsys, "robot", "render")
    assert "f1_a1_a2_a3_f2_b1_b2_b3_f3_c1_c2_c3_f4_d1_d2_d3" in render
    assert (
        "(default: 640)" in render
        and "(default: 480)" in render
        and "--seed SEED seed of the rest-posture search" in render
    )
    assert "(default: 10)" in _help(capsys, "robot", "sample")
    jobs = _help(capsys, "jobs")
    assert "$MORPHID_SERVER" in jobs and "$MORPHID_API_TOKEN" in jobs and "s3cret-token" not in jobs
    submit = _help(capsys, "jobs", "submit")
    assert "--idempotency-key" in submit and "returns the first job" in submit and "--json" in submit
    predict = _help(capsys, "predict")
    assert "(default: 3)" in predict and "confidence: the product of the 7 heads' probabilities" in predict
    demo = _help(capsys, "demo")
    assert f"about {DEMO_MINUTES} minutes on 2 cores" in demo and "(default: 400)" in demo and "(default: 60)" in demo


def test_readme_and_the_demo_help_give_the_same_duration():
    readme = (REPO / "README.md").read_text()
    assert f"(~{DEMO_MINUTES} min on 2 cores)" in readme
    assert f"What it shows (about {DEMO_MINUTES} minutes on 2 cores" in readme


# Every option away from its default, so a flag that is lost or misread shows.
CHANGED = TrainingOptions(
    architecture="bl-lstm",
    name="m1",
    width=8,
    epochs=2,
    batch_size=16,
    learning_rate=0.01,
    weight_decay=0.1,
    dropout=0.5,
    leg_loss_weight=0.5,
    noise_std=0.2,
    sensors=SensorModel(pose_delay_s=0.125, noise={"joint_std_rad": 0.002}),
    mirror=True,
    rename_legs=True,
    split_seed=7,
    test_fraction=0.3,
    val_fraction=0.2,
    patience=None,
    monitor="val_tot_acc",
    restore_best=False,
    bf16=True,
    stream=True,
    workers=2,
    use_gpu=False,
    max_failures=3,
    resume=False,
)


def _train_options(*flags: str) -> TrainingOptions:
    args = build_parser().parse_args(["train", "--dataset", "d", *flags])
    return TrainingOptions(**set_options(args, TrainingOptions))


def _flags(options: TrainingOptions) -> list[str]:
    flags = []
    for name, value in options:
        if isinstance(value, bool):
            flags.append(flag_name(name) if value else flag_name(name).replace("--", "--no-", 1))
        elif isinstance(value, BaseModel):
            flags += [flag_name(name), value.model_dump_json()]
        else:
            flags += [flag_name(name), NONE_WORD if value is None else str(value)]
    return flags


def test_every_training_option_is_a_train_flag_that_round_trips(capsys):
    assert all(CHANGED.model_dump()[name] != field.default for name, field in TrainingOptions.model_fields.items())
    assert _train_options(*_flags(CHANGED)) == CHANGED
    assert _train_options() == TrainingOptions()  # a flag left off leaves the option's default
    train = _help(capsys, "train")
    for name, field in TrainingOptions.model_fields.items():
        assert flag_name(name) in train and field.description.split()[0] in train, name
    assert "(default: 30)" in train and "(default: 0.0003)" in train


def test_the_flags_older_names_still_work():
    older = _train_options("--model", "om-pose", "--lr", "0.01", "--noise", "0.1", "--seed", "3", "--no-gpu")
    assert older == TrainingOptions(
        architecture="om-pose", learning_rate=0.01, noise_std=0.1, split_seed=3, use_gpu=False
    )


@pytest.mark.parametrize(("flags", "named"), [(["--epochs", "0"], "epochs"), (["--name", "a..b"], "name")])
def test_a_bad_training_option_is_one_line_naming_it(tmp_path, capsys, flags, named):
    assert main(["train", "--dataset", str(tmp_path), "--registry", str(tmp_path), *flags]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"morphid: error: {named}: ")


def test_a_log_gets_a_plain_line_a_period_not_redraws(monkeypatch):
    log = io.StringIO()  # not a terminal
    monkeypatch.setattr(sys, "stderr", log)
    with console.progress_bar(1000, "robots", "generate") as bar:
        for done in range(1000):
            bar.update(1)
            bar.set_postfix(rate=f"{done}/s")
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and 1 <= len(lines) <= 3  # all within one LOG_INTERVAL_S
    assert lines[-1].startswith("generate: 1000/1000 robots (100%)") and lines[-1].endswith("rate=999/s")


def test_generate_into_a_log_prints_lines_and_a_refusal_alone(tmp_path):
    command = [
        MORPHID,
        "generate",
        "--robots",
        "2",
        "--trials",
        "1",
        "--steps",
        "1",
        "--shard-size",
        "1",
        "--workers",
        "2",
        "--out",
        str(tmp_path / "d"),
    ]
    first = subprocess.run(command, capture_output=True, timeout=600)  # bytes: text mode would turn "\r" into "\n"
    assert first.returncode == 0, first.stderr
    assert b"\r" not in first.stderr and b"generate: 2/2 robots (100%)" in first.stderr
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2
    assert again.stderr.splitlines() == [
        f"morphid: error: {tmp_path / 'd'} already holds a committed dataset (meta/info.json); choose another --out"
    ]

"""The CLI as a newcomer meets it: help texts, and progress written to a log."""

import argparse
import io
import subprocess
import sys
from pathlib import Path

from morphid.services import console
from morphid.services.cli import build_parser, main
from morphid.services.cli.demo import DEMO_MINUTES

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

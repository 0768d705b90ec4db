"""`morphid demo` end to end on a handful of robots: every stage runs and prints."""

from morphid.services.demo import run_demo


def test_demo_runs_every_stage_and_prints_both_identifiers(tmp_path, capsys):
    run_demo(tmp_path / "home", robots=6, epochs=2, seed=3)
    out = capsys.readouterr().out
    assert "dataset demo-6-3: 6 robots, 12 trials" in out
    assert "training robots" in out and "held-out robots" in out
    assert "the classifier (legs-demo) beside identify (no model)" in out
    assert "whole robot right: classifier" in out and "identify 1/1" in out
    assert "babbled one trial in two worlds" in out and "camera 90 ms late" in out
    changed = next(line for line in out.splitlines() if "camera 90 ms late" in line)
    assert "kept falling" in changed or "16/16" in changed  # identified exactly in the changed world
    assert (tmp_path / "home" / "demo" / "robot.png").stat().st_size > 1000

import json
from pathlib import Path

import numpy as np
from morphid.services.cli import main
from PIL import Image

PAPER_EXAMPLE = "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"


def test_bad_code_exits_2_with_one_clear_line(capsys):
    assert main(["robot", "check", "10_9_3_11_6_0_1_0_9_0_11_0_13_3_9_1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["morphid: error: invalid code: leg 4 must mirror leg 1: expected 14_3_9_1, got 13_3_9_1"]


def test_check_prints_verdict_and_rest_posture(capsys):
    assert main(["robot", "check", PAPER_EXAMPLE]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["accepted"] and len(out["rest_posture_rad"]) == 12


def test_sample_prints_json_lines(capsys):
    assert main(["robot", "sample", "-n", "2", "--seed", "3", "-q"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(lines) == 2 and all(line["accepted"] for line in lines)


def test_urdf_command_writes_a_file(tmp_path, capsys):
    assert main(["robot", "urdf", PAPER_EXAMPLE, "-o", str(tmp_path)]) == 0
    path = capsys.readouterr().out.strip()
    assert path.endswith(".urdf") and "<robot" in Path(path).read_text()


def test_render_writes_a_readable_picture(tmp_path, capsys):
    out = tmp_path / "robot.png"
    assert main(["robot", "render", PAPER_EXAMPLE, "-o", str(out)]) == 0
    image = np.asarray(Image.open(out))
    assert image.shape[:2] == (480, 640)
    assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 50  # not a blank frame

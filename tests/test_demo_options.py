"""The main job's options for the generator's part-wise style and auto intensity: offered on the command line, checked
before the graph starts, and carried through to the generated motion and summary.json."""
from __future__ import annotations

import json

import pytest

from styleg1_bringup.demo import parse_args, run


def test_a_bad_part_is_refused_before_the_graph_starts(capsys):
    with pytest.raises(SystemExit):
        parse_args(["--style-parts", "middle"])
    assert "--style-parts" in capsys.readouterr().err


@pytest.mark.ros
def test_upper_body_style_at_the_strongest_executable_intensity(tmp_path):
    out = tmp_path / "run"
    s = run(parse_args(["--no-video", "--duration", "3", "--style-parts", "upper", "--auto-intensity",
                        "--intensity", "1", "--out", str(out)]))
    assert s["success"], s["reason"]
    saved = json.loads((out / "summary.json").read_text())
    assert saved["style_parts"] == "upper" and saved["auto_intensity"] is True
    # auto intensity chose a lambda no larger than asked for, and says how (every lambda tried, why)
    assert 0.0 <= saved["chosen_intensity"] <= 1.0, saved["chosen_intensity"]
    gen = saved["stages"]["generate"]
    assert "auto lambda" in gen and "upper" in gen, gen
    print(f"\ngenerate: {gen}")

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


def test_change_at_is_parsed_and_checked(capsys):
    a = parse_args(["--change-at", "3:1", "--change-at", "6:0:elderly"])
    assert a.change_at == [(3.0, 1.0, ""), (6.0, 0.0, "elderly")]
    assert "lockstep_speed:=1.0" in a.node_args["g1_sim_bridge"]  # a change is planned on a robot's clock
    for bad, needle in ((["--change-at", "3"], "T:LAMBDA"), (["--change-at", "x:1"], "T:LAMBDA"),
                        (["--change-at", "3:9"], "lambda must lie"), (["--change-at", "3:1:no-such-style"], "--list"),
                        (["--change-at", "3:1", "--robot", "unitree-sim"], "--realtime")):
        with pytest.raises(SystemExit):
            parse_args(bad)
        assert needle in capsys.readouterr().err, bad


def test_a_bvh_from_any_folder_is_allowed(tmp_path):
    import shutil

    from styleg1_common.paths import data_root

    clip = next(data_root().rglob("*.bvh"))
    mine = tmp_path / "mine" / "my_exemplar.bvh"
    mine.parent.mkdir()
    shutil.copyfile(clip, mine)
    a = parse_args(["--style", str(mine)])
    assert any(f"allowed_root:=" in x and str(mine.parent) in x for x in a.node_args["style_gen_node"]), a.node_args


@pytest.mark.ros
def test_a_live_change_from_the_command_line(tmp_path):
    from styleg1_bringup.bag import read_bag

    out = tmp_path / "run"
    s = run(parse_args(["--no-video", "--duration", "8", "--change-at", "2:1", "--out", str(out)]))
    assert s["success"], s["reason"]
    saved = json.loads((out / "summary.json").read_text())
    (c,) = saved["changes"]
    assert c["success"], c["message"]
    assert c["splice_time_s"] > 2.0 and "takes over" in c["message"], c
    # the spliced reference went out on /reference after the first: two references, the second the change's
    refs = read_bag(out / "bag", ["/reference"])["/reference"]
    assert len(refs) == 2, len(refs)
    print(f"\nchange: {c['message']}")

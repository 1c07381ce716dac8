"""The ROS interface table of docs/ros_interface.md (the one the README points to) is the code's topic, service and
action table (styleg1_ros.interfaces): every row names a real interface with its real type, and every interface has
a row."""
from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _rows() -> dict[str, str]:
    text = (REPO / "docs" / "ros_interface.md").read_text()
    table = text.split("## Topics, services and actions", 1)[1]
    rows: dict[str, str] = {}
    for line in table.splitlines():
        if not line.startswith("| `"):
            if rows and not line.startswith("|"):
                break
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        names = re.findall(r"`([^`]+)`", cells[0])
        types = re.findall(r"`([^`]+)`", cells[2])
        # "`lowcmd` / `lowstate`" with "`unitree_hg/msg/LowCmd` / `LowState`": the package part is shared
        pkg = types[0].rsplit("/", 1)[0]
        full = [t if "/" in t else f"{pkg}/{t}" for t in types]
        for i, n in enumerate(names):
            rows[n] = full[min(i, len(full) - 1)]
    return rows


def test_every_row_is_a_real_interface_and_every_interface_has_a_row():
    from styleg1_ros.interfaces import ACTIONS, SERVICES, TOPICS

    code = {**{k: v.msgtype for k, v in TOPICS.items()}, **SERVICES, **ACTIONS}
    rows = _rows()
    assert len(rows) > 20, rows
    wrong = {n: (t, code.get(n)) for n, t in rows.items() if code.get(n) != t}
    assert not wrong, f"rows whose name or type is not the code's: {wrong}"
    missing = sorted(set(code) - set(rows))
    assert not missing, f"interfaces without a row in docs/ros_interface.md: {missing}"

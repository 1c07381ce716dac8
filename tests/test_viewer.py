"""The browser viewer, in headless Chromium with every host but loopback unresolvable: the page loads, and the
screenshot shows the robot (non-background pixels where the G1 stands); --live serves the running graph."""
from __future__ import annotations

import shutil
import subprocess
import time

import numpy as np
import pytest

from styleg1_bringup.demo import parse_args, run

pytestmark = pytest.mark.ros

BACKGROUND = np.array([0x1E, 0x22, 0x30])  # the page's clear colour


def chromium(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    exe = shutil.which("chromium")
    assert exe, "Debian's chromium is missing (requirements/apt.txt; make setup installs it)"
    return subprocess.run([exe, "--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                           "--window-size=1280,720", "--virtual-time-budget=20000",
                           # no network: every name but loopback fails to resolve
                           "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1", *args],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def trial_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer") / "run"
    s = run(parse_args(["--no-video", "--duration", "2", "--out", str(out)]))
    assert s["success"], s["reason"]
    return out / "bag"


def test_the_viewer_page_shows_the_robot_without_network(trial_bag, tmp_path):
    import imageio.v2 as imageio

    from styleg1_bringup.view import serve

    server = serve(trial_bag, port=0)
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/?frame=40"
        dom = chromium("--dump-dom", url).stdout
        assert 'data-ready="true"' in dom, dom[-2000:]  # the module ran to its end: nothing it needed was missing
        shot = tmp_path / "viewer.png"
        chromium(f"--screenshot={shot}", url)
        img = imageio.imread(shot)[..., :3].astype(int)
    finally:
        server.shutdown()
    asked = server.handler.requests
    assert "/scene.json" in asked and any(p.startswith("/mesh/") for p in asked) and "/static/three.core.js" in asked
    # the robot stands in the middle of the 3D view (above the 150 px panel); the corners are sky
    h, w = img.shape[0] - 150, img.shape[1]
    differs = np.abs(img - BACKGROUND).sum(-1) > 60
    centre = differs[int(0.15 * h):int(0.85 * h), int(0.40 * w):int(0.60 * w)].mean()
    corner = differs[60:int(0.2 * h), w - 200:w - 20].mean()
    print(f"\nviewer screenshot {img.shape[1]}x{img.shape[0]}: non-background pixels {100 * centre:.1f} % where the "
          f"robot stands, {100 * corner:.1f} % in the sky corner")
    assert centre > 0.10 and corner < 0.02, (centre, corner)


def test_live_mode_serves_the_running_graph(tmp_path):
    import json
    import urllib.request

    from style_msgs.srv import ResetSim

    from styleg1_bringup.client import GraphClient
    from styleg1_bringup.graph import Graph, python_module
    from styleg1_bringup.view import serve
    from styleg1_ros.params import ros_params

    with Graph(tmp_path / "logs") as g:
        g.start(python_module("g1_sim_bridge", "g1_sim_bridge.node", *ros_params(mode="lockstep")))
        server = serve(None, port=0, live=True)
        c = GraphClient("viewer_test")
        try:
            url = f"http://127.0.0.1:{server.server_address[1]}/live.json"
            deadline, snap = time.monotonic() + 30, {}
            while time.monotonic() < deadline:
                c.call(ResetSim, "/g1/reset", ResetSim.Request(mode=ResetSim.Request.MODE_DEFAULT), timeout=10)
                snap = json.loads(urllib.request.urlopen(url, timeout=5).read())
                if snap["robot"] is not None:
                    break
                time.sleep(0.5)
        finally:
            c.close()
            server.shutdown()
            server.handler.live.close()
    assert snap["robot"] is not None, snap
    pelvis = snap["robot"][0]
    assert abs(pelvis[2] - 0.79) < 0.05 and len(snap["robot"]) == 30  # the default pose, every link placed
    assert snap["ghost"] is None  # no trial: no reference

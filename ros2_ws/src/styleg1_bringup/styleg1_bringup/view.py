"""A browser viewer of a trial: the G1, its reference ghost, a time slider and the tracking-error trace.

    python -m styleg1_bringup.view BAG [--port 8765] [--host 127.0.0.1]     # a recorded trial
    python -m styleg1_bringup.view --live [--port 8765]                    # the running graph (/tf, /tracker/status)

A local HTTP server and one page (``web/index.html``, ``web/app.js``) drawn with three.js, which ``make setup``
fetches from the npm registry into ``.cache/web`` (nothing is loaded from the network when the page opens: every
file comes from this server). The robot is the G1's own meshes (``.cache/g1/assets``) placed at every link's
world pose, computed here with the same kinematic chain as ``/tf`` (``g1_robot.urdf.link_poses``); the ghost is
the reference frame the tracker was following at each state (``/tracker/status.frame``). ``--live`` serves the
latest ``/tf`` trees of the robot and the ghost and the latest status instead of a bag.
"""
from __future__ import annotations

import argparse
import json
import math
import threading
import time
from functools import partial
from http import HTTPStatus
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

WEB_DIR = Path(__file__).resolve().parent / "web"
STATIC = {"three.module.js": "build/three.module.js", "three.core.js": "build/three.core.js",
          "STLLoader.js": "examples/jsm/loaders/STLLoader.js"}


def three_dir() -> Path:
    from styleg1_common.paths import repo_root

    return repo_root() / ".cache" / "web" / "three"


def model_description() -> dict:
    """Links and their visual meshes (files served under /mesh/), colours as the MJCF gives them."""
    from g1_robot.urdf import kinematic_tree

    links = []
    for lk in kinematic_tree():
        links.append({"name": lk.name, "visuals": [
            {"mesh": v.mesh_file.name, "xyz": list(v.xyz), "quat_wxyz": list(v.quat_wxyz), "rgba": list(v.rgba)}
            for v in lk.visuals]})
    return {"links": links}


def _poses(base_pos, base_quat_xyzw, joints, names: list[str]) -> list[list[float]]:
    from g1_robot.urdf import link_poses

    x, y, z, w = base_quat_xyzw
    poses = link_poses(base_pos, np.array([w, x, y, z]), joints)
    return [[round(float(c), 5) for c in (*poses[n][0], *poses[n][1])] for n in names]


def trial_scene(bag: Path) -> dict:
    """Everything the page shows of a recorded trial: per state the robot's and the ghost's link poses
    (x y z qw qx qy qz per link), the tracking error, the title."""
    from g1_robot import JOINT_NAMES

    from styleg1_bringup.analysis import _video_title, executed_motion, read_bag, recorded_reference, trial_window

    desc = model_description()
    names = [lk["name"] for lk in desc["links"]]
    m = executed_motion(bag, window_ns=trial_window(bag))
    if m.num_frames < 1:
        raise ValueError(f"{bag}: no robot states recorded")
    robot = [_poses(m.root_position[k], m.root_orientation[k], m.joint_positions[k], names) for k in range(m.num_frames)]
    ghost, error = None, None
    st = read_bag(bag, ["/tracker/status"]).get("/tracker/status")
    got = recorded_reference(bag)
    if st is not None and len(st):
        stamps = np.round(st.stamp, 6)
        pos = np.clip(np.searchsorted(stamps, np.round(m.t, 6), side="right") - 1, 0, len(stamps) - 1)
        err = np.asarray(st["tracking_error"], dtype=np.float64)[pos]
        error = [None if not math.isfinite(e) else round(float(e), 5) for e in err]
        if got is not None:
            ref = got[0]
            cols = [list(ref.joint_names).index(n) for n in JOINT_NAMES]
            frame = np.clip(np.asarray(st["frame"], dtype=np.int64)[pos], 0, ref.num_frames - 1)
            ghost = [_poses(ref.root_position[f], ref.root_orientation[f], ref.joint_positions[f][cols], names)
                     for f in frame]
    return {**desc, "title": _video_title(bag), "t": [round(float(v - m.t[0]), 4) for v in m.t], "robot": robot,
            "ghost": ghost, "error": error}


class LiveState:
    """The latest /tf trees (robot and reference ghost) and /tracker/status of the running graph."""

    def __init__(self) -> None:
        from styleg1_bringup.client import GraphClient
        from styleg1_ros.interfaces import TOPICS

        self.lock = threading.Lock()
        self.tf: dict[str, tuple[str, list[float], list[float]]] = {}  # child -> (parent, xyz, quat_wxyz)
        self.status: dict = {}
        self.client = GraphClient("styleg1_viewer")
        n = self.client.node
        n.create_subscription(TOPICS["/tf"].msg_class(), "/tf", self._on_tf, TOPICS["/tf"].qos())
        n.create_subscription(TOPICS["/tracker/status"].msg_class(), "/tracker/status", self._on_status,
                              TOPICS["/tracker/status"].qos())

    def _on_tf(self, msg) -> None:
        with self.lock:
            for ts in msg.transforms:
                tr, r = ts.transform.translation, ts.transform.rotation
                self.tf[ts.child_frame_id] = (ts.header.frame_id, [tr.x, tr.y, tr.z], [r.w, r.x, r.y, r.z])

    def _on_status(self, msg) -> None:
        with self.lock:
            self.status = {"mode": int(msg.mode), "frame": int(msg.frame), "progress": float(msg.progress),
                           "tracking_error": float(msg.tracking_error), "message": msg.message,
                           "t": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9}

    def world_poses(self, names: list[str], prefix: str = "") -> list[list[float]] | None:
        from styleg1_common.geometry import quat_mul, quat_rotate

        with self.lock:
            tf = dict(self.tf)
        out = []
        for name in names:
            p, r, frame = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), prefix + name
            for _ in range(64):  # walk up to the world
                if frame not in tf:
                    return None
                parent, xyz, rot = tf[frame]
                p, r = quat_rotate(np.asarray(rot), p) + np.asarray(xyz), quat_mul(np.asarray(rot), r)
                if parent == "world":
                    break
                frame = parent
            out.append([round(float(c), 5) for c in (*p, *r)])
        return out

    def snapshot(self, names: list[str]) -> dict:
        from styleg1_ros.messages import REFERENCE_PREFIX

        with self.lock:
            status = dict(self.status)
        return {"robot": self.world_poses(names), "ghost": self.world_poses(names, REFERENCE_PREFIX), "status": status,
                "wall": time.time()}

    def close(self) -> None:
        self.client.close()


class Handler(SimpleHTTPRequestHandler):
    scene: dict | None = None
    live: LiveState | None = None
    names: list[str] = []
    mesh_dir: Path = Path()
    requests: list[str] = []

    def log_message(self, fmt, *args) -> None:  # quiet; the paths asked for are kept for the tests
        pass

    def _send(self, body: bytes, ctype: str, status: int = 200) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        path = urlparse(self.path).path
        type(self).requests.append(path)
        if path in ("/", "/index.html"):
            return self._send((WEB_DIR / "index.html").read_bytes(), "text/html; charset=utf-8")
        if path == "/app.js":
            return self._send((WEB_DIR / "app.js").read_bytes(), "text/javascript")
        if path.startswith("/static/") and path[len("/static/"):] in STATIC:
            f = three_dir() / STATIC[path[len("/static/"):]]
            if f.is_file():
                return self._send(f.read_bytes(), "text/javascript")
            return self._send(f"{f} missing: run make setup".encode(), "text/plain", HTTPStatus.NOT_FOUND)
        if path == "/scene.json":
            body = {"mode": "bag", **self.scene} if self.scene is not None else {"mode": "live", **model_description()}
            return self._send(json.dumps(body).encode(), "application/json")
        if path == "/live.json" and self.live is not None:
            return self._send(json.dumps(self.live.snapshot(self.names)).encode(), "application/json")
        if path.startswith("/mesh/"):
            name = path[len("/mesh/"):]
            f = self.mesh_dir / name
            if "/" not in name and f.suffix.upper() == ".STL" and f.is_file():  # only the model's own mesh files
                return self._send(f.read_bytes(), "application/octet-stream")
        return self._send(b"not found", "text/plain", HTTPStatus.NOT_FOUND)


def serve(bag: Path | None, host: str = "127.0.0.1", port: int = 8765, live: bool = False) -> ThreadingHTTPServer:
    """Start the server in a thread and return it (``shutdown()`` to stop)."""
    from g1_robot import mjcf_path

    if not all((three_dir() / f).is_file() for f in STATIC.values()):
        raise FileNotFoundError(f"three.js not found in {three_dir()}: run `make setup`")
    handler = type("TrialHandler", (Handler,), {})
    handler.mesh_dir = mjcf_path().parent / "assets"
    handler.names = [lk["name"] for lk in model_description()["links"]]
    handler.requests = []
    if live:
        handler.live = LiveState()
    else:
        handler.scene = trial_scene(Path(bag))
    server = ThreadingHTTPServer((host, port), partial(handler))
    server.handler = handler
    threading.Thread(target=server.serve_forever, daemon=True, name="viewer-http").start()
    return server


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="styleg1_bringup.view", description=__doc__.splitlines()[0])
    ap.add_argument("bag", nargs="?", type=Path, help="a trial's bag folder")
    ap.add_argument("--live", action="store_true", help="show the running graph instead of a bag")
    ap.add_argument("--host", default="127.0.0.1", help="address to serve on (loopback by default)")
    ap.add_argument("--port", type=int, default=8765)
    args = ap.parse_args(argv)
    if not args.live and args.bag is None:
        ap.error("give a bag folder, or --live")
    server = serve(args.bag, args.host, args.port, args.live)
    print(f"StyleG1 viewer: http://{args.host}:{server.server_address[1]}/  (Ctrl-C stops)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    server.shutdown()
    if server.handler.live is not None:
        server.handler.live.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

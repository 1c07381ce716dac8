"""The layering of StyleG1, written down and checked from the import statements (ast, every import in a file,
function-level ones included).

Layers, bottom to top (a module may import its own layer's packages and those below):

    0  styleg1_common                      geometry, paths (numpy only)
    1  g1_robot, human_motion              the robot table / model / reference type; the human-motion library
    2  style_msgs, unitree_hg, tf2_msgs, styleg1_ros   the ROS contract: messages, topic table, run_node, parameters;
       unitree_lowlevel                    Unitree's low-level messages as bytes (packing, CRC; no rclpy)
    3  cores: style_gen_node, retarget_node, tracker_node, g1_sim_bridge, g1_hw_bridge (all but the node modules)
    4  node modules: <package>.node, g1_sim_bridge.pose_commander, g1_sim_bridge.unitree_sim
    5  styleg1_bringup                     the launcher, the demo, bag analysis

Rules: a core never imports rclpy or the ROS layer's node-facing modules, nor a node module; nothing below the
launcher imports it; training imports no node module and no launcher; g1_robot and human_motion know nothing
of each other; the cores know nothing of each other where FORBIDDEN says so (the simulated robot does not depend on
the hardware bridge: both stand on unitree_lowlevel); every package.xml declares exactly the StyleG1 packages (and
rclpy) its modules import.
"""
from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

WORKSPACE_PACKAGES = ("styleg1_common", "g1_robot", "human_motion", "style_msgs", "unitree_hg", "tf2_msgs", "styleg1_ros",
                      "unitree_lowlevel",
                      "style_gen_node", "retarget_node", "tracker_node", "g1_sim_bridge", "g1_hw_bridge", "styleg1_bringup")
LAYER = {"styleg1_common": 0, "g1_robot": 1, "human_motion": 1, "style_msgs": 2, "unitree_hg": 2, "tf2_msgs": 2,
         "styleg1_ros": 2, "unitree_lowlevel": 2,
         "style_gen_node": 3, "retarget_node": 3, "tracker_node": 3, "g1_sim_bridge": 3, "g1_hw_bridge": 3,
         "styleg1_bringup": 5}
NODE_MODULES = {"style_gen_node.node", "retarget_node.node", "tracker_node.node", "g1_sim_bridge.node",
                "g1_sim_bridge.pose_commander", "g1_sim_bridge.unitree_sim", "g1_hw_bridge.node"}
# packages of the ROS layer that are plain Python all the same (no ROS runtime)
NO_ROS = {"unitree_lowlevel"}
# the ROS runtime: allowed only in the ROS layer (NO_ROS aside), node modules and the launcher
ROS_RUNTIME = ("rclpy", "rcl_interfaces")
# packages a layer-1 package must not import from each other (independent libraries)
INDEPENDENT = {("g1_robot", "human_motion"), ("human_motion", "g1_robot")}
# edges between packages of the same or adjacent layers that the picture forbids: (importer, imported)
FORBIDDEN = {("g1_sim_bridge", "g1_hw_bridge"): "the simulated robot imports the hardware bridge",
             ("g1_hw_bridge", "g1_sim_bridge"): "the hardware bridge imports the simulator",
             ("g1_sim_bridge", "tracker_node"): "a bridge imports the tracker",
             ("g1_hw_bridge", "tracker_node"): "a bridge imports the tracker",
             # generation knows nothing of control: the trial director (styleg1_bringup) joins them
             ("style_gen_node", "tracker_node"): "the generator imports the tracker",
             ("style_gen_node", "g1_sim_bridge"): "the generator imports a bridge",
             ("style_gen_node", "g1_hw_bridge"): "the generator imports a bridge",
             ("style_gen_node", "retarget_node"): "the generator imports the retargeter"}


@dataclass(frozen=True)
class Module:
    name: str        # dotted, e.g. tracker_node.controller
    package: str     # top-level package (or "training" / "benchmarks")
    path: Path


def _modules(root: Path) -> list[Module]:
    out = []
    for pkg_dir in sorted((root / "ros2_ws" / "src").iterdir()):
        inner = pkg_dir / pkg_dir.name
        if not inner.is_dir():
            continue
        for f in sorted(inner.rglob("*.py")):
            rel = f.relative_to(pkg_dir).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out.append(Module(".".join(parts), pkg_dir.name, f))
    for top in ("training",):
        for f in sorted((root / top).rglob("*.py")):
            rel = f.relative_to(root).with_suffix("")
            out.append(Module(".".join(p for p in rel.parts if p != "__init__"), top, f))
    return out


def imports_of(path: Path, module: str) -> set[str]:
    """Absolute dotted names imported anywhere in a file (relative imports resolved against ``module``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    is_pkg = path.name == "__init__.py"
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            names.update(a.name for a in n.names)
        elif isinstance(n, ast.ImportFrom):
            if n.level:
                base = module.split(".")
                base = base if is_pkg else base[:-1]
                base = base[:len(base) - (n.level - 1)] if n.level > 1 else base
                prefix = ".".join(base + ([n.module] if n.module else []))
            else:
                prefix = n.module or ""
            names.add(prefix)
            # `from pkg import submodule` names a module too
            names.update(f"{prefix}.{a.name}" for a in n.names)
    return names


def _is_node_module(name: str) -> bool:
    return any(name == m or name.startswith(m + ".") for m in NODE_MODULES)


def declared_dependencies(package_xml: Path) -> set[str]:
    text = package_xml.read_text()
    return set(re.findall(r"<(?:exec_|build_)?depend>\s*([A-Za-z0-9_]+)\s*</", text))


def check(root: Path) -> list[str]:
    """Every violation of the rules above, one line each (empty: the tree is layered)."""
    problems: list[str] = []
    used: dict[str, set[str]] = {}
    for m in _modules(root):
        imported = imports_of(m.path, m.name)
        tops = {i.split(".")[0] for i in imported}
        used.setdefault(m.package, set()).update(t for t in tops if t in WORKSPACE_PACKAGES or t == "rclpy")
        where = f"{m.path.relative_to(root)}"
        if m.package == "training":
            for i in sorted(imported):
                if _is_node_module(i):
                    problems.append(f"{where}: training imports node module {i}")
                if i.split(".")[0] == "styleg1_bringup":
                    problems.append(f"{where}: training imports the launcher ({i})")
            continue
        is_node = _is_node_module(m.name)
        layer = 4 if is_node else LAYER.get(m.package, 3)
        for i in sorted(imported):
            top = i.split(".")[0]
            if top == m.package:
                if layer == 3 and _is_node_module(i):
                    problems.append(f"{where}: core module {m.name} imports node module {i}")
                continue
            if top in ROS_RUNTIME and (layer in (0, 1, 3) or m.package in NO_ROS):
                problems.append(f"{where}: {'core ' if layer == 3 else ''}module {m.name} imports {top}")
            if top not in LAYER:
                continue
            if (m.package, top) in INDEPENDENT:
                problems.append(f"{where}: {m.package} imports {top} (independent libraries)")
            elif (m.package, top) in FORBIDDEN:
                problems.append(f"{where}: {m.name} imports {i}: {FORBIDDEN[(m.package, top)]}")
            elif top == "styleg1_bringup" and layer < 5:
                problems.append(f"{where}: {m.name} imports the launcher ({i})")
            elif _is_node_module(i) and layer < 5:
                problems.append(f"{where}: {m.name} imports node module {i}")
            elif LAYER[top] > layer and not (layer == 4 and LAYER[top] == 3):
                problems.append(f"{where}: {m.name} (layer {layer}) imports {i} (layer {LAYER[top]})")
            elif layer == 3 and top == "styleg1_ros":
                problems.append(f"{where}: core module {m.name} imports the ROS layer ({i})")
    for pkg in WORKSPACE_PACKAGES:
        xml = root / "ros2_ws" / "src" / pkg / "package.xml"
        if pkg in ("style_msgs", "unitree_hg") or not xml.is_file():
            continue
        declared = {d for d in declared_dependencies(xml) if d in WORKSPACE_PACKAGES or d == "rclpy"}
        needed = used.get(pkg, set()) - {pkg}
        for d in sorted(needed - declared):
            problems.append(f"ros2_ws/src/{pkg}/package.xml: imports {d} but does not declare it")
        for d in sorted(declared - needed):
            problems.append(f"ros2_ws/src/{pkg}/package.xml: declares {d} but imports nothing of it")
    return problems

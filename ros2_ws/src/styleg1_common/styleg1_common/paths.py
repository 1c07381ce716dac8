"""Where the repository and the shared motion data are, found once for every package."""
from __future__ import annotations

import os
from pathlib import Path


def repo_root() -> Path:
    """The StyleG1 checkout: ``$STYLEG1_ROOT`` if set (scripts/env.sh sets it), else the first parent of this
    file holding ``ros2_ws/`` and a ``Makefile`` (works from the sources and from a colcon install)."""
    env = os.environ.get("STYLEG1_ROOT")
    if env:
        return Path(env)
    for parent in Path(__file__).resolve().parents:
        if (parent / "ros2_ws").is_dir() and (parent / "Makefile").is_file():
            return parent
    raise FileNotFoundError("cannot locate the StyleG1 checkout; set STYLEG1_ROOT")


# The tracking policy the graph deploys (tracker_node's default, auto lambda's predictor, the evaluations): one
# place, so that shipping a better policy is a one-line change.
DEPLOYED_TRACKER_POLICY = "models/tracker/path_generalist/policy.pt"

# The state estimate's learned slip correction (tracker_node.estimator.VelocityModel) the tracker runs by default.
DEPLOYED_VELOCITY_ESTIMATOR = "models/tracker/velocity_estimator/velocity.pt"


# The style and content judges (SRA / CRA / FMD): judge 1, the temporal-conv evaluation network; judge 2, a GRU
# trained apart (training.eval_classifiers). Every style figure names the judge it comes from.
JUDGES = ("models/eval/motion_eval_net.pt", "models/eval/judge_gru/motion_eval_net.pt")


def deployed_tracker_policy() -> Path:
    return repo_root() / DEPLOYED_TRACKER_POLICY


def deployed_velocity_estimator() -> Path:
    return repo_root() / DEPLOYED_VELOCITY_ESTIMATOR


def data_root() -> Path:
    """The motion-capture data: ``STYLEG1_DATA`` if set, else ``../shared/data`` beside the repository."""
    env = os.environ.get("STYLEG1_DATA")
    if env:
        return Path(env)
    return repo_root().parent / "shared" / "data"

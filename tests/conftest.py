"""Suite-wide set-up: every ROS process of a test run stays on loopback in a domain of its own, and the
one fixture that finds the read-only shared data (SPEC section 4: $STYLEG1_DATA, default
<repo>/../shared/data; under CI=true a missing data set fails instead of skipping)."""
from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

# offscreen rendering needs the GL backend chosen before mujoco is first imported
os.environ.setdefault("MUJOCO_GL", "egl")
REPO_ROOT = Path(__file__).resolve().parents[1]

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


if "ROS_DOMAIN_ID" not in os.environ or os.environ.get("STYLEG1_DOMAIN_AUTO") == "1":
    from tests.domain import claim_free_domain

    _DOMAIN, _DOMAIN_LOCK = claim_free_domain()  # the lock lives as long as this process
    os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    root = Path(os.environ.get("STYLEG1_DATA", REPO_ROOT.parent / "shared" / "data"))
    needed = [root / "bandai_namco_motion" / "dataset", root / "humanml3d_reference"]
    missing = [str(p) for p in needed if not p.is_dir()]
    if missing:
        msg = f"shared data missing: {missing} (set STYLEG1_DATA)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return root

"""Fixtures for the motion-layer tests: locate the read-only shared data set.

SPEC section 4: tests find the data through STYLEG1_DATA (default <repo>/../shared/data);
under CI=true a missing data set is a failure, otherwise the data tests are skipped.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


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

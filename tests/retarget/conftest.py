"""Fixtures for the retargeting tests: the read-only shared data set and a few real clips.

The `shared_data` fixture itself lives in tests/conftest.py.
"""
from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
BANDAI = Path("bandai_namco_motion") / "dataset"


def clip_path(root: Path, name: str) -> Path:
    part = "Bandai-Namco-Research-Motiondataset-1" if name.startswith("dataset-1") else "Bandai-Namco-Research-Motiondataset-2"
    p = root / BANDAI / part / "data" / f"{name}.bvh"
    if not p.is_file():
        pytest.fail(f"expected clip {p} is missing from the shared data")
    return p


@pytest.fixture(scope="session")
def clip(shared_data):
    """Load a clip by name as (joints (T,22,3) REP-103, fps)."""
    from retarget_node.human_input import load_bvh_rep103

    cache: dict = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_bvh_rep103(clip_path(shared_data, name))
        return cache[name]

    return get


@pytest.fixture(scope="session")
def retargeted(clip):
    """Retargeted references of real clips, computed once per session."""
    from retarget_node.core import retarget

    cache: dict = {}

    def get(name: str):
        if name not in cache:
            j, fps = clip(name)
            cache[name] = retarget(j, fps, reference_id=f"ref-{name}", source_motion_id=name)
        return cache[name]

    return get

"""Fixtures of the generator tests (helpers in gen_helpers.py)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gen_helpers import REPO, write_tiny_checkpoints  # noqa: E402


@pytest.fixture()
def tiny_dir(tmp_path) -> Path:
    return write_tiny_checkpoints(tmp_path / "models", trained=True)


@pytest.fixture()
def untrained_dir(tmp_path) -> Path:
    return write_tiny_checkpoints(tmp_path / "untrained", trained=False)


@pytest.fixture(scope="session")
def shared_bvh(shared_data) -> Path:
    p = shared_data / "bandai_namco_motion" / "dataset" / "Bandai-Namco-Research-Motiondataset-1" / "data" / "dataset-1_bow_active_001.bvh"
    if not p.is_file():
        pytest.fail(f"expected clip {p} is missing from the shared data")
    return p



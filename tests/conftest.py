"""Shared fixtures: the read-only ``../shared`` folder (spec, World.mat, reference views)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

# Tests are many small ops: one thread avoids the stalls that torch's thread pool shows on a
# busy 2-core machine (and keeps results independent of the core count).
torch.set_num_threads(1)

SHARED_DIR = Path(__file__).resolve().parents[1].parent / "shared"


def _require(path: Path) -> Path:
    if path.exists():
        return path
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true but required shared file {path} is missing")
    pytest.skip(f"{path} not present (tests that use ../shared skip outside CI)")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    return _require(SHARED_DIR)


@pytest.fixture(scope="session")
def world_mat_path() -> Path:
    return _require(SHARED_DIR / "worlds" / "World.mat")


@pytest.fixture(scope="session")
def reference_views_path() -> Path:
    return _require(SHARED_DIR / "reference" / "reference_views.npz")


@pytest.fixture(scope="session")
def paper_world(world_mat_path):
    """The reference world, ``World.from_mat(World.mat)``."""
    from neuroant.world import World

    return World.from_mat(world_mat_path)


@pytest.fixture(scope="session")
def reference_views(reference_views_path) -> dict:
    """Every array of ``reference_views.npz`` as a torch tensor."""
    import numpy as np

    d = np.load(reference_views_path)
    return {k: torch.from_numpy(np.asarray(d[k])) for k in d.files}

"""One compile cache per test session (or ``$ROSPOMDP_TEST_CACHE`` to reuse across runs)."""

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    env = os.environ.get("ROSPOMDP_TEST_CACHE")
    if env:
        return Path(env)
    return tmp_path_factory.mktemp("compiled")

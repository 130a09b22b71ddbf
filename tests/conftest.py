"""Test-session set-up: oracle results are cached in a fresh folder, so tests never read a user's cache; tests
marked slow run only with --run-slow."""

from __future__ import annotations

import os
import tempfile

import pytest

# Set before any test runs (and inherited by the CLI subprocesses the tests start).
os.environ["CRAWLER_CACHE_DIR"] = tempfile.mkdtemp(prefix="crawler-test-cache-")


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--run-slow", action="store_true", help="also run the tests marked slow (minutes each)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--run-slow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --run-slow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)

"""Test-session set-up: oracle results are cached in a fresh folder, so tests never read a user's cache."""

from __future__ import annotations

import os
import tempfile

# Set before any test runs (and inherited by the CLI subprocesses the tests start).
os.environ["CRAWLER_CACHE_DIR"] = tempfile.mkdtemp(prefix="crawler-test-cache-")

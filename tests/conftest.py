"""Test-suite settings shared by every test module.

Hypothesis runs *derandomized* and without an example database by default:
the examples a property test draws are a function of the test's code alone,
so the suite decides the same on every machine and in every run (a database
in ``.hypothesis/`` would replay examples found on one machine only).  Set
``HYPOTHESIS_PROFILE=explore`` to search with fresh random examples (and the
local database) when hunting for new failures; a failure found that way is
then pinned with ``@example``.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

from hypothesis import settings

# symfdi's user cache (designs, JAX compilations; symfdi._cache) in a fresh folder of
# this test run, for the CLI's subprocesses too, never the user's own
os.environ["SYMFDI_CACHE_DIR"] = tempfile.mkdtemp(prefix="symfdi-test-cache-")
atexit.register(shutil.rmtree, os.environ["SYMFDI_CACHE_DIR"], True)

settings.register_profile("repeatable", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

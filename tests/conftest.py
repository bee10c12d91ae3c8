"""Test-suite settings shared by every package's tests.

Hypothesis runs derandomized by default, so a test run (CI included) is reproducible: the same
examples every time, and a red run can be re-run and debugged. To search for new counterexamples,
run with ``HYPOTHESIS_PROFILE=explore`` (random examples each run); a failure it finds
belongs in the suite as a plain regression test.
"""

import os

from hypothesis import settings

settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

"""The parallel kernels' wait policy: a short spin unless the user chose one (fixedpoint/threads.py)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = "import fixedpoint, os; print(os.environ.get('OMP_WAIT_POLICY'), os.environ.get('GOMP_SPINCOUNT'))"


@pytest.mark.parametrize("given, expected", [({}, "None 300"),
                                             ({"OMP_WAIT_POLICY": "active"}, "active None"),
                                             ({"OMP_WAIT_POLICY": "PASSIVE"}, "PASSIVE None"),
                                             ({"GOMP_SPINCOUNT": "1000"}, "None 1000")])
def test_wait_policy_defaults_to_a_short_spin_and_respects_the_user(given, expected):
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**env, **given}, capture_output=True, text=True,
                         check=True, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.stdout.strip() == expected

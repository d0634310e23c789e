"""Test configuration: numba's cache in the project so JIT work survives between runs, and a guard
that no test leaves SIGPIPE at its default action (a library that resets it makes any later write
to a closed pipe kill the whole test run instead of raising BrokenPipeError)."""
import os
import signal
from pathlib import Path

import pytest

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".numba_cache"))


@pytest.fixture(autouse=True)
def _sigpipe_kept(request):
    before = signal.getsignal(signal.SIGPIPE)
    yield
    after = signal.getsignal(signal.SIGPIPE)
    if after != before:
        signal.signal(signal.SIGPIPE, before)
        pytest.fail(f"{request.node.nodeid} changed the SIGPIPE action ({before} -> {after}); restore it "
                    "after importing the library that sets it", pytrace=False)

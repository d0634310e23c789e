"""Make numba's on-disk cache safe for concurrent processes and fresh after a helper changes.

numba's ``IndexDataCacheFile.save`` reads the index, picks the first free data-file number,
rewrites the index and writes the data, with no lock. Two processes compiling *different*
specialisations of one function at the same time can pick the same number: the later data file
overwrites the earlier, and the first process's index entry then points at another
specialisation's machine code (seen here as "NRT_adapt_ndarray_to_python: descr is NULL" or
"returned a result with an exception set" in a later run). This module wraps ``save`` and
``load`` in an exclusive / shared ``fcntl`` lock on a ``.lock`` file beside the index, so the
read-modify-write is atomic across processes. Imported once by ``fixedpoint``; a no-op where
``fcntl`` does not exist.

Freshness: numba checks a cached kernel against its own source file only, but a kernel compiles
the helpers it calls (``fixedpoint.kernels``, ``cnn_array.halo``, ...) and the constants it
reads into its machine code. After an edit or a ``git pull`` that changes a helper and not its
caller, the cached caller would keep the old helper: a stale result, or a 4x slower one as met
on 2026-12-24. ``install`` adds a digest of ``HELPER_FILES`` to the source stamp of the project's
kernels that may call them, so a change to any of them recompiles those kernels (``tests/test_numba_cache.py``
checks the list against the kernels' cross-file calls).

Symbol names: numba names a compiled function's machine code after its qualified name and a
per-process counter (``FunctionIdentity._unique_ids``, from 1 in every process). This project
compiles many closures that share a qualified name (``array_kernels``' kernels for each mode pair,
serial and parallel; the stencil step loops), so two processes that compile different ones as
their n-th function give them the same symbols, and a later process that loads both from the
cache can run one's code for the other (numba issue #10486; once here, possibly this, as
"NRT_adapt_ndarray_to_python: 'descr' is NULL"). ``install`` starts the counter at a random
multiple of 2**15 below 2**63: two processes that each compile fewer than 2**15 functions give
them the same names only if they drew the same start (probability 2**-48).
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import itertools
import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not on this platform
    fcntl = None

from numba.core import bytecode, caching

__all__ = ["HELPER_FILES", "helpers_digest", "install"]

_PATCHED = "_cnnchip_patched"     # marks a numba class this module has patched (each patch once)
_ROOT = Path(__file__).resolve().parents[1]
# kernels that may compile helpers in (haptics and bench kernels call none, and may be decorated
# before fixedpoint is imported; so may cnn_array/halo.py's, cnn_array/models/spin_barrier.py's and
# cnn_array/models/dot16.py's, which call none either)
_STAMPED_DIRS = ("fixedpoint", "templates", "cnn_array", "tests")
_SELF_CONTAINED = ("cnn_array/halo.py", "cnn_array/models/spin_barrier.py", "cnn_array/models/dot16.py")
#: files whose numba functions or constants other files' kernels compile in (relative to the
#: project root): the helpers and the mode, kind and tap codes
HELPER_FILES = ("fixedpoint/kernels.py", "fixedpoint/kernels_f64.py", "fixedpoint/modes.py", "cnn_array/halo.py",
                "cnn_array/models/fixed.py", "templates/datapath.py", "cnn_array/cycle/schedule.py",
                "cnn_array/models/spin_barrier.py", "cnn_array/models/dot16.py")


@functools.cache
def helpers_digest() -> str:
    """sha256 of the ``HELPER_FILES`` (path and contents), computed once per process."""
    h = hashlib.sha256()
    for rel in HELPER_FILES:
        h.update(rel.encode())
        h.update((_ROOT / rel).read_bytes())
    return h.hexdigest()


def _stamped(path: str) -> bool:
    """Whether a kernel in ``path`` gets the helpers' digest in its cache stamp."""
    try:
        rel = Path(path).resolve().relative_to(_ROOT)
    except ValueError:
        return False
    return rel.parts[0] in _STAMPED_DIRS and rel.as_posix() not in _SELF_CONTAINED


@contextlib.contextmanager
def _locked(index_path: str, exclusive: bool):
    with open(index_path + ".lock", "a+b") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _install_stamp() -> None:
    """Add ``helpers_digest`` to the source stamp of this project's kernels (idempotent)."""
    mixin = caching._SourceFileBackedLocatorMixin
    if getattr(mixin, _PATCHED, False):
        return
    stamp = mixin.get_source_stamp

    @functools.wraps(stamp)
    def stamp_with_helpers(self):
        own = stamp(self)
        return (own, helpers_digest()) if _stamped(self._py_file) else own

    mixin.get_source_stamp = stamp_with_helpers
    setattr(mixin, _PATCHED, True)


def _install_unique_ids() -> None:
    """Start numba's function counter at a random point (see the module docstring; idempotent)."""
    ident = bytecode.FunctionIdentity
    if getattr(ident, _PATCHED, False):
        return
    ident._unique_ids = itertools.count((int.from_bytes(os.urandom(6), "little") << 15) + 1)
    setattr(ident, _PATCHED, True)


def install() -> None:
    """Add the helpers' digest to this project's kernels' cache stamps, give this process's
    compiled functions names no other process gives, and wrap numba's cache index
    read-modify-write in a file lock (idempotent). Call before any project kernel is decorated:
    a dispatcher takes its stamp when it is created."""
    _install_stamp()
    _install_unique_ids()
    cls = caching.IndexDataCacheFile
    if fcntl is None or getattr(cls, _PATCHED, False):
        return
    save, load = cls.save, cls.load

    @functools.wraps(save)
    def locked_save(self, key, data):
        with _locked(self._index_path, exclusive=True):
            return save(self, key, data)

    @functools.wraps(load)
    def locked_load(self, key):
        try:
            ctx = _locked(self._index_path, exclusive=False)
            ctx.__enter__()
        except OSError:       # read-only cache folder: nothing can race with us writing
            return load(self, key)
        try:
            return load(self, key)
        finally:
            ctx.__exit__(None, None, None)

    cls.save, cls.load = locked_save, locked_load
    setattr(cls, _PATCHED, True)

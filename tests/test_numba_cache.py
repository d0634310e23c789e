"""numba's cache stays correct when processes compile different specialisations concurrently."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path


SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    import fixedpoint  # installs the cache lock
    from numba import njit
    def make(mode):
        @njit(cache=True)
        def k(a):
            return a * mode + mode
        return k
    modes = [int(m) for m in sys.argv[1].split(",")]
    a = np.ones(4)
    for m in modes:
        got = make(m)(a)
        assert got[0] == 2 * m, (m, got)
    print("ok")
""")


def test_concurrent_compiles_share_one_cache_safely(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    script = tmp_path / "spec.py"
    script.write_text(SCRIPT)
    for _ in range(2):
        base = list(range(1, 41))
        orders = [",".join(map(str, base[k:] + base[:k])) for k in (0, 10, 20, 30)]
        procs = [subprocess.Popen([sys.executable, str(script), o], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for o in orders]
        for p in procs:
            out, err = p.communicate(timeout=300)
            assert p.returncode == 0 and "ok" in out, err[-2000:]
    # (without the lock this fails: 4 processes x 40 specialisations collide on data-file numbers)
    # a fresh process now loads every specialisation from the shared cache: all must be right
    last = ",".join(map(str, range(40, 0, -1)))
    out = subprocess.run([sys.executable, str(script), last], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr[-2000:]


# ---------------------------------------------------------------------------------------------
# freshness: a kernel's cache stamp carries the digest of the helpers it compiles in

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KERNEL_MODULES = ("cnn_array.analog.array", "cnn_array.cycle.compiled", "cnn_array.halo", "cnn_array.models.dot16",
                  "cnn_array.models.fixed", "cnn_array.models.float_discrete", "cnn_array.models.spin_barrier",
                  "cnn_array.models.stencil", "cnn_array.tiling",
                  "fixedpoint.kernels", "fixedpoint.kernels_f64", "haptics.contact", "haptics.coupling",
                  "haptics.devices", "templates.program")

STAMPS = textwrap.dedent("""
    import importlib, sys
    from numba.core.dispatcher import Dispatcher
    m = importlib.import_module(sys.argv[1])          # the first project import of this process
    from fixedpoint import numba_cache
    for name, obj in sorted(vars(m).items()):
        if isinstance(obj, Dispatcher) and obj.py_func.__module__ == m.__name__ and obj._cache is not None:
            stamp = obj._cache._cache_file._source_stamp
            has = isinstance(stamp, tuple) and stamp[1] == numba_cache.helpers_digest()
            print(name, has, numba_cache._stamped(obj.py_func.__code__.co_filename))
""")


def test_every_kernel_file_is_found():
    """KERNEL_MODULES lists every project file with a cached kernel (so the next test sees them all)."""
    found = set()
    for top in ("cnn_array", "fixedpoint", "templates", "haptics"):
        for d, _, files in os.walk(os.path.join(ROOT, top)):
            for f in files:
                path = os.path.join(d, f)
                if f.endswith(".py") and "cache=True" in Path(path).read_text():
                    found.add(os.path.relpath(path, ROOT)[:-3].replace(os.sep, "."))
    assert found == set(KERNEL_MODULES)


def test_kernels_carry_the_helpers_digest_whatever_is_imported_first(tmp_path):
    """Each kernel module imported first in a fresh process: its kernels that may compile helpers
    in have the digest in their cache stamp (so a changed helper recompiles them), the others not
    (so their stamp does not depend on import order)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    procs = {m: subprocess.Popen([sys.executable, "-c", STAMPS, m], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True) for m in KERNEL_MODULES}
    seen = 0
    for m, p in procs.items():
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
        for line in out.splitlines():
            name, has, want = line.split()
            assert has == want, f"{m}.{name}: digest in stamp {has}, expected {want}"
            seen += want == "True"
    assert seen >= 10


def test_helper_files_cover_every_cross_file_kernel_call():
    """Every file whose numba function a kernel of another file calls is in HELPER_FILES."""
    import importlib
    import inspect
    import types
    from numba.core.dispatcher import Dispatcher
    from fixedpoint.numba_cache import HELPER_FILES

    def codes(co):
        yield co
        for c in co.co_consts:
            if isinstance(c, types.CodeType):
                yield from codes(c)

    need = set()
    for name in KERNEL_MODULES:
        m = importlib.import_module(name)
        for obj in vars(m).values():
            obj = getattr(obj, "__wrapped__", obj)           # functools.cache'd kernel factories
            fn = obj.py_func if isinstance(obj, Dispatcher) else obj if inspect.isfunction(obj) else None
            if fn is None or fn.__module__ != m.__name__:
                continue
            for co in codes(fn.__code__):
                for n in co.co_names:
                    g = fn.__globals__.get(n)
                    gf = g.py_func if isinstance(g, Dispatcher) else None
                    if gf is None and inspect.isfunction(g) and "numba" in (g.__doc__ or ""):
                        gf = g                               # @overload stubs (cast_any, ...)
                    if gf is not None and os.path.abspath(inspect.getsourcefile(gf)) != os.path.abspath(m.__file__):
                        need.add(os.path.relpath(inspect.getsourcefile(gf), ROOT).replace(os.sep, "/"))
    need = {f for f in need if not f.startswith((".venv", ".."))}
    assert need and need <= set(HELPER_FILES), need - set(HELPER_FILES)


def test_the_digest_changes_with_any_helper_file(tmp_path, monkeypatch):
    from fixedpoint import numba_cache
    for rel in numba_cache.HELPER_FILES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(Path(ROOT, rel).read_bytes())
    monkeypatch.setattr(numba_cache, "_ROOT", tmp_path)
    digest = numba_cache.helpers_digest.__wrapped__
    base = digest()
    for rel in numba_cache.HELPER_FILES:
        p = tmp_path / rel
        old = p.read_bytes()
        p.write_bytes(old + b"\n# changed\n")
        assert digest() != base, rel
        p.write_bytes(old)
    assert digest() == base


UIDS = """
import fixedpoint  # noqa: F401  (installs the counter)
from numba import njit
from numba.core.bytecode import FunctionIdentity

def make(k):
    @njit
    def f(x):
        return x + k
    return f

f, g = make(1), make(2)
f(1.0), g(1.0)
a, b = (d.overloads[d.signatures[0]].fndesc.mangled_name for d in (f, g))
print(a, b)
"""


def test_two_processes_name_their_same_named_closures_apart():
    """numba names compiled code after the qualified name and a per-process counter; two processes
    compiling different closures of one name as their n-th function would give them one symbol
    (numba issue #10486). With the counter started at random, the same script run twice names its
    closures apart, and within a process the two closures differ too."""
    names = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", UIDS], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        names.append(out.stdout.split())
    (a1, b1), (a2, b2) = names
    assert a1 != b1 and a2 != b2
    assert {a1, b1}.isdisjoint({a2, b2})

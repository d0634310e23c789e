"""The fuzz corpus (tests/fuzz/): every bad input through the CLI, refused cleanly, nothing lost.

For each of the corpus files (``tests/fuzz/corpus.yaml``; written by ``tests/fuzz/make_corpus.py``)
the matching command runs in-process against a pre-existing ``--out`` folder that holds an
earlier result, and must:

- exit 2 with exactly one line on stderr, no traceback;
- name the file (its name appears in the line; command-line cases name the option) and the
  field or fault (the corpus's words for it);
- leave the ``--out`` folder byte for byte as it was, with nothing added beside it;
- finish within ``LIMIT_S`` seconds (a hang fails as a timeout).

A property-based part (hypothesis) mutates a good scene and a good template file at random and
checks the weaker contract every input must meet: exit 0, 2 or 3, never a traceback, and a
refusal is one line. ``test_reliability_table`` regenerates the table of docs/reliability.md.
"""
from __future__ import annotations

import contextlib
import io
import os
import shutil
import signal
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cnn_array import budget
from cnn_array.cli import main

ROOT = Path(__file__).resolve().parents[1]
FUZZ = ROOT / "tests" / "fuzz"
CORPUS: dict[str, str] = yaml.safe_load((FUZZ / "corpus.yaml").read_text())
BASE = FUZZ / "base"
LIMIT_S = 30
DOC = ROOT / "docs" / "reliability.md"

#: the command each kind of file goes through ({F} the file, {OUT} the --out folder)
COMMANDS = {
    "scenes": ["run", "{F}", "--out", "{OUT}"],
    "chips": ["run", "{BASE}/tiny.yaml", "--chip", "{F}", "--out", "{OUT}"],
    "meshes": ["templates", "build", "{F}", "-o", "{OUT}/t.h5"],
    "images": ["run", "--template", "EDGE", "--input", "{F}", "--out", "{OUT}"],
    "templates": ["templates", "show", "{F}"],
    "programs": ["templates", "show", "{F}"],
    "trajectories": ["haptics", "{BASE}/tiny.yaml", "--trajectory", "{F}", "--ticks", "5", "--out", "{OUT}"],
    "devices": ["haptics", "{BASE}/tiny.yaml", "--device", "{F}", "--ticks", "5", "--out", "{OUT}"],
    "grids": ["study", "quantization", "--grid", "{F}", "--out", "{OUT}"],
    "suites": ["study", "stability", "--suite", "{F}", "--out", "{OUT}"],
}
#: what an earlier result in --out looks like, per command
EARLIER = {"run": ["result.h5", "summary.json", "report.md", "deformed.png"],
           "haptics": ["latency.json", "latency_report.md"], "study": ["plan.json", "report.md", "results.json"],
           "templates": ["t.h5"], "export": ["manifest.json"]}


def _argv(rel: str, out: Path) -> list[str]:
    kind = rel.split("/")[0]
    words = (FUZZ / rel).read_text().split("\n")[:-1] if kind == "args" else COMMANDS[kind]
    subst = {"{F}": str(FUZZ / rel), "{OUT}": str(out), "{BASE}": str(BASE), "{TEMPLATE}": str(BASE / "template.h5")}
    out_args = []
    for w in words:
        for k, v in subst.items():
            w = w.replace(k, v)
        out_args.append(w)
    return out_args


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout()


def run_case(rel: str, tmp: Path) -> dict:
    """Run one corpus case; return what happened (exit code, stderr lines, folder changes, time)."""
    out = tmp / "out"
    out.mkdir()
    argv = _argv(rel, out)
    for name in EARLIER.get(argv[0], []):
        (out / name).write_text(f"an earlier {argv[0]} result: {name}\n")
    before, beside = _snapshot(out), sorted(p.name for p in tmp.iterdir())
    err, sink = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT_S)
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(sink):
            code = main(argv)
    except _Timeout:
        code = "timeout"
    except SystemExit as exc:          # argparse refuses an option this way (one line, exit 2)
        code = exc.code
    except BaseException as exc:       # an escaped exception is a finding, not a crash of the suite
        code = f"exception {type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return {"code": code, "lines": err.getvalue().strip().splitlines(), "seconds": time.perf_counter() - t0,
            "changed": _snapshot(out) != before if out.exists() else True,
            "added": sorted(p.name for p in tmp.iterdir()) != beside}


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict[str, dict]:
    cwd = os.getcwd()
    os.chdir(ROOT)                          # grids name their scene relative to the checkout
    try:
        return {rel: run_case(rel, tmp_path_factory.mktemp("case")) for rel in CORPUS}
    finally:
        os.chdir(cwd)


def _verdict(rel: str, o: dict) -> str | None:
    """None when the case was refused cleanly, else what went wrong."""
    if o["code"] != 2:
        return f"exit {o['code']}"
    if len(o["lines"]) != 1:
        return f"{len(o['lines'])} lines on stderr: {o['lines'][:3]}"
    line = o["lines"][0]
    if "Traceback" in line:
        return "a traceback"
    if not rel.startswith("args/") and Path(rel).name not in line:
        return f"the file is not named: {line}"
    if CORPUS[rel].lower() not in line.lower():
        return f"{CORPUS[rel]!r} not in: {line}"
    if o["changed"] or o["added"]:
        return "the --out folder (or its parent) changed"
    if o["seconds"] > LIMIT_S:
        return f"took {o['seconds']:.0f} s"
    return None


def test_the_corpus_is_large_and_complete():
    files = {str(p.relative_to(FUZZ)) for p in FUZZ.rglob("*") if p.is_file() and p.parent.name in
             (*COMMANDS, "args")}
    assert files == set(CORPUS), sorted(files ^ set(CORPUS))[:5]
    assert len(CORPUS) >= 150


@pytest.mark.parametrize("rel", sorted(CORPUS))
def test_bad_input_is_refused_cleanly(rel, outcomes):
    why = _verdict(rel, outcomes[rel])
    assert why is None, f"{rel}: {why}"


def test_reliability_table(outcomes):
    """Regenerate the table of docs/reliability.md from this run (between its markers)."""
    rows = {}
    for rel, o in outcomes.items():
        kind = rel.split("/")[0]
        r = rows.setdefault(kind, [0, 0, 0])
        r[0] += 1
        r[1 if _verdict(rel, o) is None else 2] += 1
    total = [sum(r[i] for r in rows.values()) for i in range(3)]
    lines = ["| input kind | tried | refused cleanly | other |", "|---|---|---|---|"]
    lines += [f"| {k} | {r[0]} | {r[1]} | {r[2]} |" for k, r in sorted(rows.items())]
    lines.append(f"| **all** | **{total[0]}** | **{total[1]}** | **{total[2]}** |")
    table = "\n".join(lines)
    text = DOC.read_text()
    a, b = "<!-- fuzz table: tests/test_fuzz.py writes it -->", "<!-- end fuzz table -->"
    new = text[:text.index(a) + len(a)] + "\n" + table + "\n" + text[text.index(b):]
    if new != text:
        tmp = DOC.with_suffix(".md.tmp")
        tmp.write_text(new)
        os.replace(tmp, DOC)
    assert total[2] == 0, table


# ------------------------------------------------------------------------------------ property-based

GOOD_SCENE = yaml.safe_load((BASE / "tiny.yaml").read_text())
# hostile but small: a valid net of a million cells is a long run, not a bad input (the corpus holds the absurd ones)
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-2000, 2000), st.floats(allow_nan=True),
                   st.text(max_size=12), st.lists(st.integers(-5, 20), max_size=4), st.dictionaries(
                       st.text(max_size=6), st.integers(), max_size=2))


def _mutate(doc: dict, path: list, value) -> dict:
    """``doc`` with the entry at ``path`` replaced by ``value`` (or deleted for the sentinel ...)."""
    out = yaml.safe_load(yaml.safe_dump(doc))
    node = out
    for k in path[:-1]:
        node = node[k]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def _paths(doc, prefix=()):
    for k, v in doc.items():
        yield [*prefix, k]
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


PATHS = list(_paths(GOOD_SCENE))


def _contract(argv: list[str]) -> tuple[int | str, list[str]]:
    err, sink = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(LIMIT_S)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(sink):
            code = main(argv)
    except _Timeout:
        code = "timeout"
    except SystemExit as exc:
        code = exc.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return code, err.getvalue().strip().splitlines()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(PATHS), value=st.one_of(st.just(...), VALUES))
def test_mutated_scenes_keep_the_contract(tmp_path, monkeypatch, path, value):
    # a mutation may ask for a legitimately long run (a net of 10^5 vertices): the run budget is
    # lowered below the time limit, so such a run must be refused in one line, not started
    monkeypatch.setattr(budget, "MAX_SECONDS", LIMIT_S / 3)
    f = tmp_path / "mutated.yaml"
    f.write_text(yaml.safe_dump(_mutate(GOOD_SCENE, path, value)))
    out = tmp_path / "out"
    shutil.rmtree(out, ignore_errors=True)
    code, lines = _contract(["run", str(f), "--out", str(out)])
    assert code in (0, 2, 3), (path, value, code, lines)
    assert not any("Traceback" in ln for ln in lines)
    if code == 2:
        assert len(lines) == 1 and "mutated.yaml" in lines[0], (path, value, lines)


DATASETS = ("nbr", "weights", "mass", "damping", "fixed", "rest", "faces")
H5_VALUES = st.one_of(st.just("delete"), st.just("nan"), st.just("inf"), st.just("huge"), st.just("negative"),
                      st.just("empty"), st.just("text"), st.just("transpose"))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(DATASETS), how=H5_VALUES)
def test_mutated_template_files_keep_the_contract(tmp_path, name, how):
    f = tmp_path / "mutated.h5"
    shutil.copyfile(BASE / "template.h5", f)
    with h5py.File(f, "r+") as h:
        data = h[name][()]
        del h[name]
        if how != "delete":
            new = {"nan": lambda d: np.full(d.shape, np.nan), "inf": lambda d: np.full(d.shape, np.inf),
                   "huge": lambda d: np.full(d.shape, 1e300), "negative": lambda d: -np.abs(d) - 1,
                   "empty": lambda d: np.zeros((0,) + d.shape[1:], d.dtype), "text": lambda d: np.bytes_(b"x"),
                   "transpose": lambda d: d.T.copy()}[how](data)
            h.create_dataset(name, data=new)
    code, lines = _contract(["templates", "show", str(f)])
    assert code in (0, 2), (name, how, code, lines)
    if code == 2:
        assert len(lines) == 1 and "mutated.h5" in lines[0] and "Traceback" not in lines[0], (name, how, lines)

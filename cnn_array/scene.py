"""Scenes: YAML files (safe_load + schema) saying what to run; see docs/scenes.md for the schema.

A deformation scene names a mesh, a material, an operator, fixed cells, loads, a chip, an
integrator, dt and a duration (or ``until: steady``), a model and outputs. An image scene names a
standard template and an input image instead.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cnn_array.loads import profile_factor
from cnn_array.schema import Doc
from templates.material import Material

if TYPE_CHECKING:
    from templates.nets import Net

__all__ = ["DEFAULT", "GENERATORS", "HERE", "image_scene", "Load", "load_scene", "MODELS", "names", "PROFILES",
           "resolve", "Scene", "scene_summary"]

HERE = Path(__file__).resolve().parent / "scenes"
DEFAULT = "fig3-ellipsoid"
MODELS = ("exact", "float", "fixed", "cycle", "analog", "rtl")   # cnn_array.levels.REGISTRY
PROFILES = ("step", "ramp", "sine")
DEFORMATION_OUTPUTS = ("u", "v", "trace")
IMAGE_OUTPUTS = ("y",)
GENERATORS = ("ellipsoid", "shoe", "plane")     # templates.nets functions


@dataclass
class Load:
    """A point force on one vertex: force vector (N) times a time profile (a load spread over a
    region is one of these per cell, each with the cell's share of the force)."""

    vertex: int
    force: np.ndarray
    profile: dict

    def factor(self, t: np.ndarray) -> np.ndarray:
        """Profile value at times t (s): step 1, ramp min(t/t_ramp, 1), sine sin(2 pi f t)."""
        return profile_factor(self.profile, t)


@dataclass
class Scene:
    """A validated scene."""

    name: str
    description: str
    kind: str                         # "deformation" | "image"
    source: str
    text: str
    chip: str
    integrator: str
    model: str
    outputs: list
    net: Net | None = None
    material: Material | None = None
    operator: str = "navier"
    fixed: np.ndarray | None = None
    loads: list = field(default_factory=list)
    dt: float = 0.0
    duration: float | None = None
    steady_tol: float | None = None
    max_duration: float = 10.0
    template_name: str | None = None
    image: np.ndarray | None = None

    @property
    def hash(self) -> str:
        """sha256 of the scene text, and of an image scene's pixels (float64, C order) after it
        (recorded in results). Computed when asked: a 256 x 256 image takes 0.3 ms, which a
        ``run_template`` call that reports nothing need not pay."""
        h = hashlib.sha256(self.text.encode())
        if self.kind == "image" and self.image is not None:
            h.update(np.ascontiguousarray(self.image, np.float64).tobytes())
        return h.hexdigest()


def names() -> list[str]:
    """Shipped scene names."""
    return sorted(p.stem for p in HERE.glob("*.yaml"))


def resolve(name_or_path: str | None) -> Path:
    """Path of a shipped scene by name, or of a scene file; None is the embedded default."""
    if name_or_path is None:
        return HERE / f"{DEFAULT}.yaml"
    p = Path(name_or_path)
    if p.is_file():
        return p
    q = HERE / f"{name_or_path}.yaml"
    if q.is_file():
        return q
    raise ValueError(f"no scene {name_or_path!r}: not a file and not a shipped scene ({', '.join(names())})")


def _mesh(doc: Doc) -> Net:
    m = doc.sub("mesh")
    if m.has("file"):
        m.check_keys({"file"})
        from templates.meshfile import load_mesh
        path = Path(m.text("file"))
        if not path.is_absolute():
            path = Path(doc.where).parent / path
        return load_mesh(path)
    from templates import nets
    gen = m.text("generator", choices=GENERATORS)
    params = {k: v for k, v in m.data.items() if k != "generator"}
    for k, v in params.items():
        if isinstance(v, list):
            params[k] = tuple(v)
    try:
        return getattr(nets, gen)(**params)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{doc.where}: mesh: bad parameters for generator {gen!r}: {str(exc).splitlines()[0]}") from None


def _fixed(doc: Doc, net: Net) -> np.ndarray:
    n = net.V.shape[0]
    if not doc.has("fixed"):
        return np.zeros(0, np.int64)
    f = doc.sub("fixed")
    f.check_keys({"ids", "rows", "region"})
    ids: list[int] = []
    if f.has("ids"):
        v = f.raw("ids")
        if not (isinstance(v, list) and all(isinstance(i, int) and 0 <= i < n for i in v)):
            f.fail("ids", f"a list of vertex ids in 0..{n - 1}", v)
        ids += v
    if f.has("rows"):
        if net.grid is None:
            f.fail("rows", "ids or region (this mesh has no grid rows)")
        rows, cols = net.grid
        v = f.raw("rows")
        if not (isinstance(v, list) and all(isinstance(r, int) and -rows <= r < rows for r in v)):
            f.fail("rows", f"a list of row numbers in 0..{rows - 1} (negative counts from the end)", v)
        for r in v:
            ids += list(range((r % rows) * cols, (r % rows + 1) * cols))
    if f.has("region"):
        ids += np.flatnonzero(_region(f.sub("region"), net)).tolist()
    return np.unique(np.asarray(ids, np.int64))


def _point(d: Doc, key: str, net: Net) -> np.ndarray:
    """A point of the net's dimension under ``key`` (m)."""
    p = d.raw(key)
    dim = net.V.shape[1]
    if not (isinstance(p, list) and len(p) == dim):
        d.fail(key, f"a point of {dim} coordinates (m)", p)
    pd = Doc({str(c): x for c, x in enumerate(p)}, d.where, f"{d.path}.{key}")
    return np.array([pd.number(str(c)) for c in range(dim)])


def _region(r: Doc, net: Net) -> np.ndarray:
    """(n,) bool: the vertices of a region, ``{axis: x|y|z, below: m, above: m}`` (a slab) or
    ``{near: [x, y, z], radius: m}`` (a ball); refused when it holds no vertex."""
    n = net.V.shape[0]
    if r.has("near"):
        r.check_keys({"near", "radius"})
        sel = np.linalg.norm(net.V - _point(r, "near", net), axis=1) <= r.number("radius", positive=True)
    else:
        r.check_keys({"axis", "below", "above"})
        ax = "xyz".index(r.text("axis", choices=("x", "y", "z")))
        x = net.V[:, ax] if net.V.shape[1] > ax else np.zeros(n)
        sel = np.ones(n, bool)
        if r.has("below"):
            sel &= x <= r.number("below")
        if r.has("above"):
            sel &= x >= r.number("above")
    if not sel.any():
        r.fail("near" if r.has("near") else "axis", "a region that contains at least one vertex")
    return sel


def _nearest_vertex(d: Doc, net: Net) -> int:
    """The vertex nearest a point given in metres (``{nearest: [x, y, z]}``): a load placed by
    position stays on the same part of the surface whatever the net's resolution."""
    d.check_keys({"nearest"})
    return int(np.argmin(np.linalg.norm(net.V - _point(d, "nearest", net), axis=1)))


def _spread(d: Doc, net: Net, fixed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells and weights (summing to 1) of a load spread over a region by the cells' dual areas,
    as a uniform traction on that part of the surface (so the load means the same at any net
    size); fixed cells in the region take no share."""
    from templates.operators import vertex_areas
    sel = _region(d, net)
    sel[fixed] = False
    if not sel.any():
        d.fail("near" if d.has("near") else "axis", "a region with at least one free vertex (all of its vertices "
               "are fixed)")
    ids = np.flatnonzero(sel)
    a = vertex_areas(net.V, net.F)[ids]
    return ids, a / a.sum()


def _loads(doc: Doc, net: Net, L: int, fixed: np.ndarray) -> list[Load]:
    raw = doc.raw("loads", [])
    if not isinstance(raw, list):
        doc.fail("loads", "a list of {vertex, force, profile}", raw)
    n = net.V.shape[0]
    out = []
    for k, item in enumerate(raw):
        d = Doc(item, doc.where, f"loads[{k}]") if isinstance(item, dict) else doc.fail(f"loads[{k}]", "a mapping")
        d.check_keys({"vertex", "spread", "force", "profile"})
        if d.has("spread") == d.has("vertex"):
            d.fail("vertex", "either vertex (a point load) or spread (a region sharing the force by area), not both",
                   d.raw("vertex"))
        if d.has("spread"):
            cells, share = _spread(d.sub("spread"), net, fixed)
        else:
            v = d.raw("vertex")
            if v == "top":
                v = int(np.argmax(net.V[:, -1]))
            elif isinstance(v, dict):
                v = _nearest_vertex(Doc(v, doc.where, f"loads[{k}].vertex"), net)
            if not (isinstance(v, int) and 0 <= v < n):
                d.fail("vertex", f"a vertex id in 0..{n - 1}, 'top' or {{nearest: [x, y, z]}} (m)", v)
            cells, share = np.array([v]), np.ones(1)
        f = d.raw("force")
        if not (isinstance(f, list) and len(f) == L):
            d.fail("force", f"a list of {L} numbers (N)", f)
        fd = Doc({str(c): x for c, x in enumerate(f)}, doc.where, f"loads[{k}].force")
        f = [fd.number(str(c)) for c in range(L)]
        p = d.raw("profile", "step")
        prof = {"kind": p} if isinstance(p, str) else p
        pd = Doc(prof, doc.where, f"loads[{k}].profile") if isinstance(prof, dict) else d.fail("profile", "step, ramp or sine")
        kind = pd.text("kind", choices=PROFILES)
        prof = {"kind": kind}
        if kind == "ramp":
            prof["t_ramp"] = pd.number("t_ramp", positive=True)
        if kind == "sine":
            prof["freq"] = pd.number("freq", positive=True)
        out += [Load(int(c), w * np.asarray(f, dtype=np.float64), dict(prof)) for c, w in zip(cells, share)]
    return out


def named(where: str | Path, exc: Exception) -> ValueError:
    """``exc`` as a ValueError whose one line names ``where`` (prefixed unless it already does)."""
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    w = str(where)
    return ValueError(msg if (w in msg or Path(w).name in msg) else f"{w}: {msg}")


def load_scene(name_or_path: str | None = None) -> Scene:
    """Load and validate a scene (shipped name, path, or None for the embedded default); every
    refusal is one line naming the scene file."""
    path = resolve(name_or_path)
    try:
        return _load(path)
    except ValueError as exc:
        raise named(path, exc) from None


def _load(path: Path) -> Scene:
    doc = Doc.load(path)
    common = {"name", "description", "chip", "integrator", "model", "outputs"}
    base = dict(name=doc.text("name", path.stem), description=doc.text("description", ""), source=str(path),
                text=path.read_text(), chip=doc.text("chip", "falcon-fpga"),
                model=doc.text("model", "fixed", choices=MODELS))
    outputs = doc.raw("outputs", [])
    kind_outputs = IMAGE_OUTPUTS if doc.has("template") else DEFORMATION_OUTPUTS
    if not (isinstance(outputs, list) and all(isinstance(o, str) for o in outputs)):
        doc.fail("outputs", f"a list of output names ({', '.join(kind_outputs)})", outputs)
    for o in outputs:
        if o not in kind_outputs:
            doc.fail("outputs", f"output names of this scene kind: {', '.join(kind_outputs)}", o)
    if doc.has("template"):
        doc.check_keys(common | {"template", "input"})
        from cnn_array import library
        card = library.load(doc.text("template"))
        if not doc.has("input"):
            doc.fail("input", "the input image: {image: FILE} or {pattern: shapes|random, size: [rows, cols]}")
        inp = doc.sub("input")
        inp.check_keys({"pattern", "size", "image", "seed"})
        if inp.has("image"):
            from cnn_array.images import read_image
            p = Path(inp.text("image"))
            image = read_image(p if p.is_absolute() else path.parent / p)
        else:
            from cnn_array.patterns import make
            size = inp.raw("size", [64, 64])
            if not (isinstance(size, list) and len(size) == 2 and all(isinstance(s, int) and s >= 3 for s in size)):
                inp.fail("size", "[rows, cols] with each >= 3", size)
            image = make(inp.text("pattern", "shapes"), size[0], size[1], int(inp.number("seed", 0, integer=True)))
        return Scene(kind="image", integrator=doc.text("integrator", "chua_yang", choices=("chua_yang", "fsr")),
                     outputs=outputs or ["y"], template_name=card.name, image=image, **base)
    doc.check_keys(common | {"mesh", "material", "operator", "fixed", "loads", "dt", "duration", "until", "tol",
                             "max_duration"})
    from templates.template import VARIANTS
    net = _mesh(doc)
    md = doc.sub("material")
    # YAML 1.1 reads 1.0e4 (no exponent sign) as a string; numbers are parsed through Doc.number
    mat = Material.from_dict({k: md.number(k) for k in md.data}, where=f"{doc.where}: material")
    sc = Scene(kind="deformation", integrator=doc.text("integrator", "symplectic_euler",
                                                       choices=("symplectic_euler", "forward_euler")),
               outputs=outputs or ["u", "v"], net=net, material=mat,
               operator=doc.text("operator", "navier", choices=VARIANTS), fixed=_fixed(doc, net),
               dt=doc.number("dt", positive=True), **base)
    sc.loads = _loads(doc, net, net.V.shape[1], sc.fixed)
    if doc.has("until"):
        doc.text("until", choices=("steady",))
        if doc.has("duration"):
            doc.fail("duration", "either duration or until: steady (with tol and max_duration), not both",
                     doc.raw("duration"))
        if not doc.has("tol"):
            doc.fail("tol", "a tolerance with until: steady: the largest velocity (m/s) that counts as steady")
        sc.steady_tol = doc.number("tol", positive=True)
        sc.max_duration = doc.number("max_duration", 10.0, positive=True)
    else:
        for k in ("tol", "max_duration"):
            if doc.has(k):
                doc.fail(k, "this field only with until: steady", doc.raw(k))
        sc.duration = doc.number("duration", positive=True)
    n = net.V.shape[0]
    if sc.fixed.size == n:
        doc.fail("fixed", f"some free cells: all {n} cells are fixed, so nothing can move", None)
    if sc.fixed.size == 0:
        doc.fail("fixed", "at least one fixed cell: a net nobody holds has no static solution (a rigid motion), "
                 "so no program can be scaled for it", None)
    held = set(sc.fixed.tolist())
    for k, ld in enumerate(sc.loads):
        if ld.vertex in held:
            raise ValueError(f"{doc.where}: loads[{k}].vertex: vertex {ld.vertex} is fixed, so its load would do "
                             "nothing; load a free vertex or free that one")
    return sc


def image_scene(template: str, image: np.ndarray | str | Path, chip: str = "falcon-fpga", model: str = "fixed",
                integrator: str = "chua_yang", name: str | None = None) -> Scene:
    """An image scene built from values, not text: standard template ``template`` on ``image`` (an
    (M, N) array in [-1, 1], black = +1, or an image file path)."""
    from cnn_array import library
    card = library.load(template)
    if model not in MODELS:
        raise ValueError(f"model: expected one of {', '.join(MODELS)}, got {model!r}")
    if integrator not in ("chua_yang", "fsr"):
        raise ValueError(f"integrator: expected chua_yang or fsr for an image scene, got {integrator!r}")
    src = "array"
    if isinstance(image, (str, Path)):
        from cnn_array.images import read_image
        src = str(Path(image).resolve())
        image = read_image(image)
    img = np.asarray(image, dtype=np.float64)
    where = src if src != "array" else "image"
    if img.ndim != 2 or min(img.shape) < 3:
        raise ValueError(f"{where}: expected a 2-D image of at least 3 x 3 pixels, got shape {img.shape}")
    if not np.all(np.isfinite(img)) or np.abs(img).max() > 1.0:
        raise ValueError(f"{where}: expected finite values in [-1, 1] (black = +1, white = -1)")
    stem = Path(src).stem if src != "array" else f"{img.shape[0]}x{img.shape[1]}"
    text = json.dumps({"template": card.name, "input": src, "chip": chip, "model": model, "integrator": integrator,
                       "shape": list(img.shape)})               # the pixels join ``Scene.hash``
    return Scene(name=name or f"{card.name.lower()}-{stem}", description=f"{card.name} on {src}", kind="image",
                 source=src, text=text, chip=chip, integrator=integrator, model=model, outputs=["y"],
                 template_name=card.name, image=img)


def scene_summary(sc: Scene) -> dict:
    """JSON-able description of a scene (for reports)."""
    d = {"name": sc.name, "kind": sc.kind, "chip": sc.chip, "integrator": sc.integrator, "model": sc.model,
         "hash": sc.hash}
    if sc.kind == "deformation":
        d.update(cells=int(sc.net.V.shape[0]), layers=int(sc.net.V.shape[1]), operator=sc.operator,
                 fixed=int(sc.fixed.size), dt=sc.dt, duration=sc.duration, steady_tol=sc.steady_tol,
                 material=json.loads(json.dumps(sc.material.__dict__)))
    else:
        d.update(template=sc.template_name, shape=list(sc.image.shape))
    return d

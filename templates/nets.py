"""Triangle nets: the rest shape of a soft object's surface, and how it maps onto a chip.

A :class:`Net` is plain arrays (``V`` rest positions in metres, ``F`` triangles) plus, for grid nets,
the chip layout: vertex ``r * cols + c`` sits on chip cell (r, c), and every triangle edge joins
cells within one 3 x 3 neighbourhood (column ``cols - 1`` neighbours column 0 when ``wrap_cols``).
That locality is what lets a net run cell-for-vertex on an M x N chip (docs/operators.md).

Generators (all validated by :func:`templates.validate.validate_net`):

- :func:`ellipsoid` -- latitude/longitude grid, rows at cell-centred polar angles (or evenly between
  holes of a given polar radius), two small open pole holes (traction-free boundaries), columns wrap;
- :func:`shoe` -- a boot-like tube (toe cap, flat sole, rounded heel, ankle shaft), columns wrap
  around the cross-section, rows run from the toe tip to the ankle; open collar or capped ankle;
- :func:`plane` -- a rectangular patch split into right triangles, optionally jittered.

Orientation: triangles are counter-clockwise seen from outside (closed-ish surfaces) or from +z
(planar nets). See docs/operators.md for the choices and their consequences.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from templates.validate import validate_net

__all__ = ["boundary_vertices", "ellipsoid", "grid_offset", "MAX_VERTICES", "neighbour_table", "Net", "plane", "ring_angles",
           "shoe"]


@dataclass(frozen=True, eq=False)
class Net:
    """A triangle net: rest positions, triangles, and (for grid nets) the chip layout.

    ``V``: (n, 3) float64 rest positions in metres ((n, 2) for 2-D planar nets).
    ``F``: (m, 3) int64 vertex ids, consistently oriented (CCW seen from outside / from +z).
    ``grid``: (rows, cols) when vertex ``r * cols + c`` maps to chip cell (r, c); ``None`` for a
    general mesh. ``wrap_cols``: column ``cols - 1`` neighbours column 0. ``name``: short label.
    ``params``: JSON-serialisable generator parameters (provenance).

    The arrays are stored read-only; equality and hashing are by identity (use :meth:`mesh_hash`
    to compare geometry).
    """

    V: np.ndarray
    F: np.ndarray
    grid: tuple[int, int] | None
    wrap_cols: bool
    name: str
    params: dict

    def __post_init__(self) -> None:
        V = np.ascontiguousarray(self.V, dtype=np.float64)
        F = np.ascontiguousarray(self.F, dtype=np.int64)
        V.setflags(write=False)
        F.setflags(write=False)
        object.__setattr__(self, "V", V)
        object.__setattr__(self, "F", F)
        if self.grid is not None:
            rows, cols = self.grid
            if rows * cols != V.shape[0]:
                raise ValueError(f"net {self.name!r}: grid {rows}x{cols} does not match {V.shape[0]} vertices; "
                                 "give grid=(rows, cols) with rows*cols == n or grid=None")
            object.__setattr__(self, "grid", (int(rows), int(cols)))
        if self.wrap_cols and (self.grid is None or self.grid[1] < 3):
            raise ValueError(f"net {self.name!r}: wrap_cols needs a grid with at least 3 columns; "
                             "set wrap_cols=False or give the grid")

    def mesh_hash(self) -> str:
        """Hex sha256 of ``V`` (float64, C order) bytes followed by ``F`` (int64, C order) bytes."""
        h = hashlib.sha256()
        h.update(self.V.tobytes())
        h.update(self.F.tobytes())
        return h.hexdigest()


def _grid_faces(rows: int, cols: int, wrap: bool, flip: bool) -> np.ndarray:
    """Two triangles per grid quad (r, c)-(r+1, c+1), diagonal from (r+1, c) to (r, c+1).

    Unflipped, the corners run (r,c) -> (r+1,c) -> (r,c+1): counter-clockwise when the row
    direction crossed with the column direction points outwards.
    """
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols if wrap else cols - 1), indexing="ij")
    r, c = r.ravel(), c.ravel()
    c1 = (c + 1) % cols
    a, b, d, e = r * cols + c, (r + 1) * cols + c, r * cols + c1, (r + 1) * cols + c1
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([b, e, d], 1)])
    return F[:, ::-1].copy() if flip else F


#: the most vertices a generated net may have (1024 x 1024): a template of a 3-layer net holds
#: 81 coefficient words per vertex, so this bound keeps a template near a gigabyte
MAX_VERTICES = 1 << 20


def _check_size(what: str, rows: int, cols: int, min_rows: int, min_cols: int) -> tuple[int, int]:
    """(rows, cols) as ints, or ValueError if not whole numbers, below the minimum or above ``MAX_VERTICES``."""
    if int(rows) != rows or int(cols) != cols or rows < min_rows or cols < min_cols:
        raise ValueError(f"{what}: grid {rows}x{cols} is too small or not integer; "
                         f"give rows >= {min_rows} and cols >= {min_cols}")
    if int(rows) * int(cols) > MAX_VERTICES:
        raise ValueError(f"{what}: grid {int(rows)}x{int(cols)} has {int(rows) * int(cols)} vertices, more than the "
                         f"{MAX_VERTICES} a generated net may have; give fewer rows or cols")
    return int(rows), int(cols)


def _positive(what: str, **values: float) -> None:
    for k, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{what}: {k} = {v!r} must be a positive finite length in metres")


def ring_angles(rows: int, pole_angle: float | None = None) -> np.ndarray:
    """Polar angles (rad) of the ``rows`` latitude rings of :func:`ellipsoid` (row r is ring r)."""
    if pole_angle is None:
        return np.pi * (np.arange(rows) + 0.5) / rows
    if rows < 2:
        raise ValueError(f"ring_angles: rings between two pole holes need rows >= 2, got {rows}")
    return pole_angle + (np.pi - 2.0 * pole_angle) * np.arange(rows) / (rows - 1)


def ellipsoid(rows: int = 20, cols: int = 20, semi_axes: tuple[float, float, float] = (0.05, 0.04, 0.03),
              pole_angle: float | None = None) -> Net:
    """Latitude/longitude grid net on the ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 (metres).

    Row r is the latitude ring at polar angle theta_r = pi (r + 1/2) / rows (cell-centred, so no
    vertex sits on a pole), column c is at longitude phi_c = 2 pi c / cols; vertex r * cols + c is
    (a sin theta cos phi, b sin theta sin phi, c cos theta). Columns wrap. The rings r = 0 and
    r = rows - 1 bound two small open pole holes of polar radius pi / (2 rows): traction-free
    boundaries (a fan to a pole vertex would join one cell to all ``cols`` columns, and closing the
    hole with triangles among ring vertices needs edges between columns two or more apart).
    The paper's Fig. 3 object is rows = cols = 20 (400 points). Triangles are CCW from outside.

    ``pole_angle`` (rad, 0 < pole_angle < pi/2) fixes the holes instead: the rings then run evenly
    from theta_0 = pole_angle to pi - pole_angle, theta_r = theta_0 + (pi - 2 theta_0) r / (rows - 1),
    so nets of any size are the same object (two holes of that polar radius) refined; None keeps the
    cell-centred rings, whose holes shrink as the rows grow (pole_angle = pi / (2 rows) gives the
    same rings up to rounding). docs/operators.md says what each choice does to the stable step.
    """
    rows, cols = _check_size("ellipsoid", rows, cols, 2, 3)
    a, b, c = (float(x) for x in semi_axes)
    _positive("ellipsoid", a=a, b=b, c=c)
    if pole_angle is not None:
        pole_angle = float(pole_angle)
        if not (np.isfinite(pole_angle) and 0.0 < pole_angle < np.pi / 2):
            raise ValueError(f"ellipsoid: pole_angle = {pole_angle!r} rad must lie in (0, pi/2): the polar "
                             "radius of the two pole holes (or leave it out for cell-centred rings)")
    theta = ring_angles(rows, pole_angle)
    phi = 2 * np.pi * np.arange(cols) / cols
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    V = np.stack([a * np.sin(th) * np.cos(ph), b * np.sin(th) * np.sin(ph), c * np.cos(th)], -1).reshape(-1, 3)
    F = _grid_faces(rows, cols, wrap=True, flip=False)
    hole = "" if pole_angle is None else f", pole_angle={pole_angle!r}"
    where = f"ellipsoid({rows}, {cols}, semi_axes={(a, b, c)}{hole})"
    validate_net(V, F, where)
    params = {"generator": "ellipsoid", "rows": int(rows), "cols": int(cols), "semi_axes": [a, b, c]}
    if pole_angle is not None:                  # the parameters remake the net: recorded when given
        params["pole_angle"] = pole_angle
    return Net(V, F, (rows, cols), True, "ellipsoid", params)


# Shoe shape in normalised units (rescaled to the requested bounding box at the end).
_TOE_TIP, _TOE_BASE, _BEND_X = 1.0, 0.84, 0.30   # x of toe tip, toe-cap base, start of the heel bend
_SOLE_DEPTH, _BEND_R = 0.09, 0.16                # spine height above the flat sole; heel bend radius
_SHAFT_TOP, _ANKLE_CAP = 0.46, 0.07              # spine z at the collar; ankle cap length (closed)


def _shoe_spine(s: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spine point (x, z), outer normal (x, z) and cap scale (0..1] at spine parameter ``s``.

    ``s`` is arc length from the toe-cap base backwards along the sole, round the heel bend, up
    the shaft; negative ``s`` is inside the toe cap, ``s`` beyond the shaft inside the ankle cap.
    The outer normal points to the sole under the foot, backwards (heel, calf) along the shaft.
    """
    foot = _TOE_BASE - _BEND_X
    bend = 0.5 * np.pi * _BEND_R
    shaft = _SHAFT_TOP - (_SOLE_DEPTH + _BEND_R)
    toe_len = _TOE_TIP - _TOE_BASE
    P = np.zeros((s.size, 2))
    N = np.zeros((s.size, 2))
    k = np.ones(s.size)
    toe = s < 0
    alpha = 0.5 * np.pi * (1 + s[toe] / _TOE_ARC)        # 0 at the tip, pi/2 at the cap base
    P[toe] = np.stack([_TOE_BASE + toe_len * np.cos(alpha), np.full(alpha.size, _SOLE_DEPTH)], 1)
    N[toe] = (0.0, -1.0)
    k[toe] = np.sin(alpha)
    ft = (s >= 0) & (s < foot)
    P[ft] = np.stack([_TOE_BASE - s[ft], np.full(ft.sum(), _SOLE_DEPTH)], 1)
    N[ft] = (0.0, -1.0)
    bd = (s >= foot) & (s < foot + bend)
    beta = -0.5 * np.pi - (s[bd] - foot) / _BEND_R
    N[bd] = np.stack([np.cos(beta), np.sin(beta)], 1)
    P[bd] = np.array([_BEND_X, _SOLE_DEPTH + _BEND_R]) + _BEND_R * N[bd]
    up = s >= foot + bend
    z = _SOLE_DEPTH + _BEND_R + (s[up] - foot - bend)
    if closed:
        top = s[up] > foot + bend + shaft
        gamma = 0.5 * np.pi * (s[up][top] - foot - bend - shaft) / _ANKLE_ARC  # 0 at cap base -> pi/2 at top
        z[top] = _SHAFT_TOP + _ANKLE_CAP * np.sin(gamma)
        ku = np.ones(up.sum())
        ku[top] = np.cos(gamma)
        k[up] = ku
    P[up] = np.stack([np.full(up.sum(), _BEND_X - _BEND_R), z], 1)
    N[up] = (-1.0, 0.0)
    return P, N, k


_TOE_ARC = 0.25 * np.pi * ((_TOE_TIP - _TOE_BASE) + 0.12)  # spine-parameter length of the toe cap
_ANKLE_ARC = 0.25 * np.pi * (_ANKLE_CAP + 0.12)           # ... and of the ankle cap


def shoe(rows: int = 24, cols: int = 20, length: float = 0.26, width: float = 0.10, height: float = 0.14,
         closed: bool = True) -> Net:
    """Boot-like grid net: toe cap, flat sole, rounded heel, ankle shaft (paper Fig. 4 stand-in).

    The surface is a tube round a spine that runs from the toe tip back along the sole, bends up
    round the heel (a quarter circle) and rises to the ankle. Rows are stations along the spine
    (row 0 at the toe tip), columns go round the cross-section and wrap. The cross-section is a
    superellipse (exponent 3, flat sole) on the sole/heel side and an ellipse on the upper side,
    whose width and instep height vary along the foot. The toe is a cap: rows at cell-centred cap
    angles leave a small open hole at the toe tip (like the ellipsoid's poles). ``closed=True`` caps
    the ankle the same way (one more small hole on top); ``closed=False`` ends the net at an open
    ankle collar (last row), a traction-free boundary. The result is scaled per axis to exactly
    ``length`` (x, heel back at x = 0 to toe tip), ``width`` (y, centred) and ``height`` (z, sole
    at z = 0) in metres. Triangles are CCW from outside. Needs rows >= 8, cols >= 6.
    """
    rows, cols = _check_size("shoe", rows, cols, 8, 6)
    _positive("shoe", length=length, width=width, height=height)
    foot = _TOE_BASE - _BEND_X
    bend = 0.5 * np.pi * _BEND_R
    shaft = _SHAFT_TOP - (_SOLE_DEPTH + _BEND_R)
    s_end = foot + bend + shaft + (_ANKLE_ARC if closed else 0.0)
    span = s_end + _TOE_ARC
    t = (np.arange(rows) + 0.5) / (rows if closed else rows - 0.5)  # cell-centred; open: last row on collar
    s = -_TOE_ARC + span * t
    P, N, k = _shoe_spine(s, closed)
    # half-width, upper (instep) depth as functions of spine parameter; sole-side depth is constant
    knots = [-_TOE_ARC, 0.0, 0.16, 0.40, foot, foot + bend, s_end]
    half_w = np.interp(s, knots, [0.17, 0.17, 0.19, 0.15, 0.14, 0.13, 0.13])
    top_d = np.interp(s, knots, [0.05, 0.05, 0.07, 0.11, 0.10, 0.10, 0.10])
    phi = 2 * np.pi * np.arange(cols) / cols
    cph, sph = np.cos(phi), np.sin(phi)
    eta = np.where(sph >= 0, np.sign(cph) * np.abs(cph) ** (2 / 3), cph)      # across (y)
    zeta = np.where(sph >= 0, np.abs(sph) ** (2 / 3), sph)                    # along outer normal
    depth = np.where(zeta[None, :] >= 0, _SOLE_DEPTH, top_d[:, None])
    off_n = k[:, None] * depth * zeta[None, :]
    x = P[:, 0:1] + off_n * N[:, 0:1]
    z = P[:, 1:2] + off_n * N[:, 1:2]
    y = k[:, None] * half_w[:, None] * eta[None, :]
    V = np.stack([x, y, z], -1).reshape(-1, 3)
    lo, hi = V.min(axis=0), V.max(axis=0)
    V = (V - np.array([lo[0], 0.5 * (lo[1] + hi[1]), lo[2]])) * (np.array([length, width, height]) / (hi - lo))
    F = _grid_faces(rows, cols, wrap=True, flip=True)
    where = f"shoe({rows}, {cols}, length={length}, width={width}, height={height}, closed={closed})"
    validate_net(V, F, where)
    return Net(V, F, (rows, cols), True, "shoe", {"generator": "shoe", "rows": int(rows), "cols": int(cols),
               "length": float(length), "width": float(width), "height": float(height), "closed": bool(closed)})


def plane(rows: int = 21, cols: int = 21, size: tuple[float, float] = (0.1, 0.1), jitter: float = 0.0,
          seed: int = 0, diagonal: str = "right", dim: int = 3) -> Net:
    """Rectangular patch [0, sx] x [0, sy] (metres) as a rows x cols grid of right triangles.

    Vertex r * cols + c rests at (sx c / (cols - 1), sy r / (rows - 1)) (+ z = 0 when ``dim`` = 3;
    ``dim`` = 2 returns V of shape (n, 2)). Each grid quad is split by one diagonal:
    ``"right"`` joins (r, c) to (r+1, c+1) (a "/" seen with x right, y up), ``"left"`` joins
    (r+1, c) to (r, c+1) ("\\"), ``"alternate"`` alternates them in a checkerboard (valence 4 and 8).
    On the unjittered net every diagonal is the hypotenuse of two right triangles, so its cotangent
    weight is zero and the Laplacian is the 5-point stencil (paper eq. 11).
    ``jitter`` (dimensionless, 0 <= jitter < 0.25) moves each interior vertex by independent
    uniform offsets in [-jitter, jitter] x the grid spacing per axis (``seed`` for numpy's
    default_rng); below 0.25 no triangle can invert, and the nets then hold obtuse triangles.
    Triangles are CCW seen from +z. Columns do not wrap.
    """
    rows, cols = _check_size("plane", rows, cols, 2, 2)
    sx, sy = (float(v) for v in size)
    _positive("plane", sx=sx, sy=sy)
    if diagonal not in ("right", "left", "alternate"):
        raise ValueError(f"plane: diagonal={diagonal!r} is not known; use 'right', 'left' or 'alternate'")
    if not (0.0 <= jitter < 0.25):
        raise ValueError(f"plane: jitter={jitter!r} is outside [0, 0.25); give a fraction of the grid spacing")
    if dim not in (2, 3):
        raise ValueError(f"plane: dim={dim!r}; use 2 for (n, 2) positions or 3 for (n, 3) with z = 0")
    hx, hy = sx / (cols - 1), sy / (rows - 1)
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    XY = np.stack([c.ravel() * hx, r.ravel() * hy], 1)
    if jitter > 0:
        interior = ((r > 0) & (r < rows - 1) & (c > 0) & (c < cols - 1)).ravel()
        rng = np.random.default_rng(seed)
        XY[interior] += rng.uniform(-jitter, jitter, (int(interior.sum()), 2)) * np.array([hx, hy])
    qr, qc = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    qr, qc = qr.ravel(), qc.ravel()
    a, b = qr * cols + qc, qr * cols + qc + 1                 # (r, c), (r, c+1)
    d, e = (qr + 1) * cols + qc, (qr + 1) * cols + qc + 1     # (r+1, c), (r+1, c+1)
    use_right = {"right": np.ones(qr.size, bool), "left": np.zeros(qr.size, bool),
                 "alternate": (qr + qc) % 2 == 0}[diagonal]
    t1 = np.where(use_right[:, None], np.stack([a, b, e], 1), np.stack([a, b, d], 1))
    t2 = np.where(use_right[:, None], np.stack([a, e, d], 1), np.stack([b, e, d], 1))
    F = np.concatenate([t1, t2])
    V = XY if dim == 2 else np.column_stack([XY, np.zeros(len(XY))])
    where = f"plane({rows}, {cols}, size={(sx, sy)}, jitter={jitter}, seed={seed}, diagonal={diagonal!r})"
    validate_net(V, F, where)
    return Net(V, F, (rows, cols), False, "plane", {"generator": "plane", "rows": int(rows), "cols": int(cols),
               "size": [sx, sy], "jitter": float(jitter), "seed": int(seed), "diagonal": diagonal, "dim": int(dim)})


def neighbour_table(F: np.ndarray, n: int) -> np.ndarray:
    """One-ring neighbour ids, shape (n, kmax) int64, each row sorted ascending and padded with -1.

    ``F`` is (m, 3) vertex ids, ``n`` the vertex count; kmax is the largest valence (0 if no edges).
    Vertex j is a neighbour of i when some triangle holds the edge ij.
    """
    F = np.asarray(F, dtype=np.int64)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]])
    key = np.unique(i * n + j)                 # sorted by i, then j
    i, j = key // n, key % n
    counts = np.bincount(i, minlength=n)
    kmax = int(counts.max()) if n else 0
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    table = np.full((n, kmax), -1, dtype=np.int64)
    table[i, np.arange(key.size) - start[i]] = j
    return table


def boundary_vertices(F: np.ndarray, n: int) -> np.ndarray:
    """Boolean mask (n,) of vertices on a boundary edge (an edge in exactly one triangle)."""
    F = np.asarray(F, dtype=np.int64)
    a, b = F.ravel(), F[:, [1, 2, 0]].ravel()
    key, count = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_counts=True)
    edge = key[count == 1]
    mask = np.zeros(n, dtype=bool)
    mask[edge // n] = True
    mask[edge % n] = True
    return mask


def grid_offset(net: Net, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Chip offsets (dr, dc), each int64 in {-1, 0, 1}, from vertex i to vertex j of a grid net.

    Column wrap is applied when ``net.wrap_cols``. Raises ``ValueError`` if the net has no grid or
    a pair is not within one 3 x 3 neighbourhood (such a net cannot map cell-for-vertex).
    """
    if net.grid is None:
        raise ValueError(f"net {net.name!r} has no chip grid; grid offsets need a grid net (use a neighbour table)")
    rows, cols = net.grid
    i, j = np.broadcast_arrays(np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64))
    dr = j // cols - i // cols
    dc = j % cols - i % cols
    if net.wrap_cols:
        dc = (dc + 1) % cols - 1
    far = (np.abs(dr) > 1) | (np.abs(dc) > 1)
    if far.any():
        k = int(np.flatnonzero(far.ravel())[0])
        a, b = int(i.ravel()[k]), int(j.ravel()[k])
        raise ValueError(f"net {net.name!r}: vertices {a} -> {b} are {int(dr.ravel()[k])} rows, "
                         f"{int(dc.ravel()[k])} columns apart, outside the 3x3 neighbourhood; "
                         "this pair cannot be a template tap (use a neighbour-table chip)")
    return dr, dc

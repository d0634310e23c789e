"""Nets, mesh files and validation: grid locality, geometry against closed forms, bad-mesh refusal."""
from __future__ import annotations

import hashlib
from pathlib import Path

import meshio
import numpy as np
import pytest

from templates.meshfile import load_mesh
from templates.nets import (MAX_VERTICES, Net, boundary_vertices, ellipsoid, grid_offset, neighbour_table, plane,
                           ring_angles, shoe)
from templates.validate import validate_net

BAD = Path(__file__).parent / "data" / "bad_meshes"


def _edges(F: np.ndarray) -> np.ndarray:
    return np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)


def _signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    P = V[F]
    return float(np.einsum("md,md->m", P[:, 0], np.cross(P[:, 1], P[:, 2])).sum() / 6.0)


def _min_angle_deg(V: np.ndarray, F: np.ndarray) -> float:
    P = V[F]
    out = []
    for k in range(3):
        a, b = P[:, (k + 1) % 3] - P[:, k], P[:, (k + 2) % 3] - P[:, k]
        c = np.einsum("md,md->m", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return float(np.min(out))


GRID_NETS = [
    ellipsoid(20, 20),
    ellipsoid(7, 9, (1.0, 2.0, 0.5)),
    shoe(24, 20, closed=True),
    shoe(24, 20, closed=False),
    shoe(9, 6),
    plane(6, 7, diagonal="right"),
    plane(6, 7, diagonal="left"),
    plane(6, 7, diagonal="alternate"),
    plane(9, 8, jitter=0.2, seed=4),
]


def _net_id(n: Net) -> str:
    return f"{n.name}-{n.grid[0]}x{n.grid[1]}-{n.params.get('diagonal', n.params.get('closed', ''))}"


@pytest.mark.parametrize("net", GRID_NETS, ids=_net_id)
def test_grid_nets_have_only_3x3_local_edges(net: Net) -> None:
    # independent check: row/column distance of every edge, with column wrap if the net wraps
    rows, cols = net.grid
    E = _edges(net.F)
    dr = np.abs(E[:, 0] // cols - E[:, 1] // cols)
    dc = np.abs(E[:, 0] % cols - E[:, 1] % cols)
    if net.wrap_cols:
        dc = np.minimum(dc, cols - dc)
    assert dr.max() <= 1 and dc.max() <= 1
    dR, dC = grid_offset(net, E[:, 0], E[:, 1])
    assert np.array_equal(np.abs(dR), dr) and np.array_equal(np.abs(dC), dc)
    validate_net(net.V, net.F, net.name)  # generators hand out clean nets


def test_grid_offset_signs_and_refusal() -> None:
    net = ellipsoid(5, 6)
    dr, dc = grid_offset(net, np.array([0, 0, 7]), np.array([5, 6, 0]))   # (0,0)->(0,5) wraps to -1
    assert dr.tolist() == [0, 1, -1] and dc.tolist() == [-1, 0, -1]
    with pytest.raises(ValueError, match="outside the 3x3 neighbourhood"):
        grid_offset(net, 0, 2)
    with pytest.raises(ValueError, match="no chip grid"):
        grid_offset(Net(net.V, net.F, None, False, "g", {}), 0, 1)


def test_mesh_hash_is_sha256_of_v_then_f_bytes() -> None:
    net = plane(4, 5, jitter=0.1)
    ref = hashlib.sha256(np.ascontiguousarray(net.V, np.float64).tobytes()
                         + np.ascontiguousarray(net.F, np.int64).tobytes()).hexdigest()
    assert net.mesh_hash() == ref
    assert plane(4, 5, jitter=0.1, seed=1).mesh_hash() != ref
    assert not net.V.flags.writeable and not net.F.flags.writeable


def test_ellipsoid_points_lie_on_the_surface_and_face_outwards() -> None:
    a, b, c = 0.05, 0.04, 0.03
    net = ellipsoid(20, 20, (a, b, c))
    assert net.V.shape == (400, 3) and net.wrap_cols and net.grid == (20, 20)
    x, y, z = net.V.T
    assert np.abs(x**2 / a**2 + y**2 / b**2 + z**2 / c**2 - 1).max() < 1e-12
    P = net.V[net.F]
    normal = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    assert (np.einsum("md,md->m", normal, P.mean(axis=1)) > 0).all()  # star-shaped about 0: outward
    # two open pole holes of cols boundary edges each, nothing else open
    bd = boundary_vertices(net.F, 400)
    assert np.array_equal(np.flatnonzero(bd), np.r_[0:20, 380:400])


def test_ellipsoid_area_converges_to_sphere_minus_pole_caps() -> None:
    # unit sphere with two polar caps of half-angle pi/(2 rows) removed: area 4 pi cos(pi/(2 rows))
    errs = []
    for k in (20, 40, 80):
        net = ellipsoid(k, k, (1.0, 1.0, 1.0))
        P = net.V[net.F]
        area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1).sum()
        errs.append(abs(area - 4 * np.pi * np.cos(np.pi / (2 * k))) / (4 * np.pi))
    assert errs[-1] < 1e-3
    assert np.log2(errs[0] / errs[1]) > 1.8 and np.log2(errs[1] / errs[2]) > 1.8   # O(h^2)


def test_ellipsoid_with_fixed_pole_holes_refines_one_object() -> None:
    # pole_angle fixed: the rims sit at polar angles theta_0 and pi - theta_0 at every size, the rings
    # are evenly spaced between them, and the area converges to the sphere's minus the two caps of
    # half-angle theta_0, 4 pi cos(theta_0), at O(h^2)
    th0 = 0.2
    errs = []
    for k in (10, 20, 40, 80):
        net = ellipsoid(k, k, (1.0, 1.0, 1.0), pole_angle=th0)
        z = net.V[:, 2].reshape(k, k)
        theta = np.arccos(np.clip(z[:, 0], -1, 1))
        assert theta[0] == pytest.approx(th0, abs=1e-7) and theta[-1] == pytest.approx(np.pi - th0, abs=1e-7)
        assert np.allclose(np.diff(theta), (np.pi - 2 * th0) / (k - 1), atol=1e-7)
        assert np.ptp(z, axis=1).max() < 1e-15                      # each row is one latitude ring
        P = net.V[net.F]
        area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1).sum()
        errs.append(abs(area - 4 * np.pi * np.cos(th0)) / (4 * np.pi))
        assert ellipsoid(**{k_: v for k_, v in net.params.items() if k_ != "generator"}).mesh_hash() == net.mesh_hash()
    assert errs[-1] < 1e-3
    assert all(np.log2(a / b) > 1.8 for a, b in zip(errs, errs[1:]))          # O(h^2)


def test_pole_angle_of_the_cell_centred_rings_gives_the_default_net() -> None:
    for k in (2, 5, 20, 33):
        assert np.allclose(ring_angles(k, np.pi / (2 * k)), ring_angles(k), rtol=0, atol=1e-14)
        a, b = ellipsoid(k, 7), ellipsoid(k, 7, pole_angle=np.pi / (2 * k))
        assert np.abs(a.V - b.V).max() < 1e-15 and np.array_equal(a.F, b.F)
        assert "pole_angle" not in a.params and b.params["pole_angle"] == np.pi / (2 * k)
    with pytest.raises(ValueError, match="rows >= 2"):
        ring_angles(1, 0.1)


@pytest.mark.parametrize("bad", [0.0, -0.1, np.pi / 2, 2.0, float("nan"), float("inf")])
def test_pole_angle_out_of_range_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=r"pole_angle = .* must lie in \(0, pi/2\)"):
        ellipsoid(10, 10, pole_angle=bad)


@pytest.mark.parametrize("closed", [True, False])
def test_shoe_bounding_box_orientation_and_holes(closed: bool) -> None:
    L, W, H = 0.26, 0.10, 0.14
    net = shoe(24, 20, L, W, H, closed=closed)
    lo, hi = net.V.min(axis=0), net.V.max(axis=0)
    assert np.allclose(lo, [0, -W / 2, 0], atol=1e-15) and np.allclose(hi, [L, W / 2, H], rtol=1e-12)
    bd = np.flatnonzero(boundary_vertices(net.F, len(net.V)))
    assert np.array_equal(bd, np.r_[0:20, 460:480])       # toe-tip hole and ankle hole/collar
    V, F = net.V, net.F
    if not closed:  # close the collar with a fan to its centroid before measuring the volume
        ring = np.arange(460, 480)
        V = np.vstack([V, V[ring].mean(axis=0)])
        F = np.vstack([F, np.stack([ring, np.roll(ring, -1), np.full(20, 480)], 1)])
    vol = _signed_volume(V, F)
    assert vol > 0                                      # CCW seen from outside
    assert 0.2 < vol / (L * W * H) < 0.6                # a shoe fills part of its box
    assert _min_angle_deg(net.V, net.F) > 2.0           # slender near the toe tip, not degenerate


def test_plane_geometry_jitter_and_dims() -> None:
    net = plane(5, 7, size=(0.3, 0.2))
    assert net.V.shape == (35, 3) and np.all(net.V[:, 2] == 0)
    assert np.allclose(net.V[7 * 2 + 3, :2], [0.15, 0.1])
    assert plane(5, 7, dim=2).V.shape == (35, 2)
    P = net.V[net.F]
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    assert (np.cross(e1, e2)[:, 2] > 0).all()                     # CCW from +z
    areas = 0.5 * np.cross(e1, e2)[:, 2]
    assert np.isclose(areas.sum(), 0.06, rtol=1e-13)
    jit = plane(9, 9, jitter=0.2, seed=3)
    bd = boundary_vertices(jit.F, 81)
    regular = plane(9, 9)
    assert np.array_equal(jit.V[bd], regular.V[bd])               # boundary stays on the rectangle
    moved = np.abs(jit.V - regular.V)[~bd, :2]
    assert moved.max() <= 0.2 * 0.1 / 8 + 1e-15 and moved.min() >= 0
    assert not np.array_equal(jit.V, plane(9, 9, jitter=0.2, seed=4).V)
    for bad in ({"jitter": 0.25}, {"diagonal": "up"}, {"dim": 4}, {"size": (0, 1)}):
        with pytest.raises(ValueError, match="plane"):
            plane(4, 4, **bad)


@pytest.mark.parametrize("gen", [plane, ellipsoid, shoe])
def test_generated_nets_are_bounded_and_take_whole_number_sizes(gen) -> None:
    # a size far beyond memory is refused before anything is allocated, naming the bound
    with pytest.raises(ValueError, match=f"{gen.__name__}: grid 26919406x20 has 538388120 vertices, more than the "
                                         f"{MAX_VERTICES}"):
        gen(26919406.0, 20)
    with pytest.raises(ValueError, match="not integer"):
        gen(10.5, 10)
    net = gen(10.0, 10.0)                                  # YAML may give 10.0: the same net as 10
    assert net.grid == (10, 10) and net.F.dtype.kind == "i" and np.array_equal(net.V, gen(10, 10).V)


def test_neighbour_table_matches_set_construction() -> None:
    for net in (plane(6, 5, jitter=0.2, seed=2, diagonal="alternate"), ellipsoid(6, 7), shoe(9, 6)):
        n = len(net.V)
        ring = [set() for _ in range(n)]
        for a, b, c in net.F.tolist():
            ring[a] |= {b, c}
            ring[b] |= {a, c}
            ring[c] |= {a, b}
        T = neighbour_table(net.F, n)
        assert T.shape == (n, max(map(len, ring))) and T.dtype == np.int64
        for i in range(n):
            row = T[i][T[i] >= 0]
            assert row.tolist() == sorted(ring[i]) and (T[i][len(row):] == -1).all()


# --- bad meshes: every file in tests/data/bad_meshes is refused in one clear line -------------

BAD_CASES = {
    "degenerate_triangle.obj": r"degenerate triangle 1 \[1, 3, 3\] repeats a vertex",
    "zero_area.off": r"triangle 1 \[1, 3, 4\] has zero area",
    "non_manifold_edge.obj": r"non-manifold edge \[0, 1\] is shared by 3 triangles",
    "flipped_triangle.ply": r"inconsistent orientation: edge \[2, 0\]",
    "duplicate_vertex.obj": r"duplicate vertices 0 and 4",
    "unused_vertex.off": r"vertex 3 is in no triangle",
    "nan_coordinate.obj": r"vertex 2 has a non-finite coordinate",
    "empty.obj": r"empty mesh",
    "quads.obj": r"non-triangle cells \(quad\); only triangles are supported",
    "out_of_range_index.obj": r"vertex id out of range",
}


def test_bad_mesh_corpus_is_complete() -> None:
    assert sorted(p.name for p in BAD.iterdir()) == sorted(BAD_CASES)


@pytest.mark.parametrize("name", sorted(BAD_CASES))
def test_bad_mesh_is_refused_with_one_line(name: str) -> None:
    with pytest.raises(ValueError, match=BAD_CASES[name]) as info:
        load_mesh(BAD / name)
    msg = str(info.value)
    assert "\n" not in msg and name in msg and "; " in msg     # one line: where, what; how to fix


def test_validate_net_refuses_array_level_faults() -> None:
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(ValueError, match="expected integers"):
        validate_net(V, np.array([[0.0, 1, 2]]), "t")
    with pytest.raises(ValueError, match="expected \\(m, 3\\) triangles"):
        validate_net(V, np.array([[0, 1, 2, 0]]), "t")
    with pytest.raises(ValueError, match="appears more than once"):
        validate_net(V, np.array([[0, 1, 2], [1, 2, 0]]), "t")
    with pytest.raises(ValueError, match="clockwise"):
        validate_net(V[:, :2], np.array([[0, 2, 1]]), "t")
    with pytest.raises(ValueError, match="zero area"):         # sliver below the relative tolerance
        validate_net(np.array([[0.0, 0], [1, 0], [0.5, 1e-11]]), np.array([[0, 1, 2]]), "t")
    validate_net(np.array([[0.0, 0], [1, 0], [0.5, 1e-9]]), np.array([[0, 1, 2]]), "t")  # above it


@pytest.mark.parametrize("ext", ["obj", "ply", "off", "vtk", "stl"])
def test_load_mesh_round_trip(tmp_path: Path, ext: str) -> None:
    net = ellipsoid(8, 9)
    path = tmp_path / f"e.{ext}"
    meshio.write(path, meshio.Mesh(net.V, [("triangle", net.F)]))
    got = load_mesh(path)
    assert got.grid is None and not got.wrap_cols and got.name == "e"
    # same triangles as point triples (STL may renumber vertices), to float32 precision for STL
    key = lambda V, F: np.sort(np.round(V[F].reshape(len(F), -1), 6), axis=0)
    assert np.array_equal(key(got.V, got.F), key(net.V, net.F))


def test_load_mesh_unreadable_file(tmp_path: Path) -> None:
    p = tmp_path / "junk.ply"
    p.write_text("this is not a ply file\n")
    with pytest.raises(ValueError, match="cannot be read as a mesh"):
        load_mesh(p)
    with pytest.raises(ValueError, match="no such file"):
        load_mesh(tmp_path / "missing.obj")

"""Contact on the deformed surface (libigl as the point-to-triangle oracle) and the virtual coupling."""
from __future__ import annotations

import warnings

import igl
import numpy as np
import pytest

from haptics.contact import ContactDetector, ContactTracker, closest_point_on_mesh
from haptics.coupling import VirtualCoupling, felt_stiffness_bound
from haptics.devices import load_device
from haptics.loop import ServoLoop
from haptics.mass_spring import LinearMassSpringModel
from haptics.trajectories import push


def _grid(n=6, h=0.01):
    ix, iy = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    V = np.column_stack([ix.ravel() * h, iy.ravel() * h, np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])  # counter-clockwise seen from +z
    return V, F


def test_point_triangle_matches_libigl():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(60, 3))
    F = rng.integers(0, 60, size=(80, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    P = rng.normal(scale=2.0, size=(300, 3))
    P[:20] = V[F[:20, 0]] * 0.3 + V[F[:20, 1]] * 0.3 + V[F[:20, 2]] * 0.4  # points on triangles
    u = rng.normal(scale=0.1, size=V.shape)                                  # a deformed surface
    sq, _, C = igl.point_mesh_squared_distance(P, V + u, F)
    for p, s, c in zip(P, sq, C):
        j, k, q, d2, nrm = closest_point_on_mesh(p, V, u, F)
        a, b, c_ = (V + u)[F[j]]
        assert np.allclose(nrm, np.cross(b - a, c_ - a) / np.linalg.norm(np.cross(b - a, c_ - a)))
        assert d2 == pytest.approx(s, rel=1e-9, abs=1e-24)
        assert np.allclose(q, c, atol=1e-9)


def test_nearest_vertex_uses_the_deformed_surface():
    V, _ = _grid()
    det = ContactDetector(V, capture_radius=0.004)
    x = np.array([0.021, 0.02, 0.0])           # at rest, vertex (2, 2) is nearest
    assert det.detect(x, np.zeros_like(V)).index == 2 * 6 + 2
    u = np.zeros_like(V)
    u[3 * 6 + 3] = [0.021 - 0.03, 0.0, 0.0]    # move vertex (3, 3) onto the stylus
    c = det.detect(x + [0, 0.01, 0], u)
    assert c.index == 3 * 6 + 3 and c.distance == pytest.approx(0.0, abs=1e-15)
    assert det.detect(x + [0, 0, 0.01], np.zeros_like(V)) is None  # outside the capture radius


def test_triangle_query_on_the_deformed_surface_and_its_normal():
    V, F = _grid()
    det = ContactDetector(V, capture_radius=0.01, triangles=F)
    u = np.zeros_like(V)
    u[:, 2] = -0.003                                # whole sheet pushed down 3 mm
    c = det.detect(np.array([0.024, 0.027, 0.001]), u)
    assert c.distance == pytest.approx(0.004, abs=1e-12)
    assert np.allclose(c.point, [0.024, 0.027, -0.003]) and np.allclose(c.normal, [0, 0, 1])
    assert np.allclose(V[c.index, :2], [0.02, 0.03])  # the closest triangle's vertex nearest the contact point


def test_push_is_unilateral_and_pull_attaches():
    V, F = _grid()
    u = np.zeros_like(V)
    push_t = ContactTracker(ContactDetector(V, 0.005, triangles=F), "push")
    assert push_t.update(np.array([0.02, 0.02, 0.002]), u) == -1       # above: no contact
    i = push_t.update(np.array([0.02, 0.02, -0.001]), u)                # below: contact
    assert i == 2 * 6 + 2
    assert push_t.update(np.array([0.02, 0.02, -0.001]), u) == i
    assert push_t.update(np.array([0.02, 0.02, 0.0005]), u) == -1      # back out: released
    pull_t = ContactTracker(ContactDetector(V, 0.005, triangles=F), "pull")
    j = pull_t.update(np.array([0.02, 0.02, 0.001]), u)
    assert j == 2 * 6 + 2
    assert pull_t.update(np.array([0.02, 0.02, 0.5]), u) == j           # stays attached far away


def test_coupling_force_formula():
    c = VirtualCoupling(300.0, 2.0)
    f = c.force(np.array([0, 0, -0.01]), np.array([0, 0, -0.1]), np.array([0, 0, -0.004]), np.array([0, 0, 0.05]))
    assert np.allclose(f, [0, 0, 300 * -0.006 + 2.0 * -0.15])
    # the loop's compiled path writes the same floats into the cell's row of a force array
    rng = np.random.default_rng(3)
    rest, u, v = rng.standard_normal((3, 50, 3))
    out = np.zeros((50, 3))
    for _ in range(200):
        i = int(rng.integers(50))
        xs, vs = rng.standard_normal((2, 3))
        out[:] = 0.0
        got = c.force_on(xs, vs, rest, u, v, i, out)
        assert np.array_equal(got, c.force(xs, vs, rest[i] + u[i], v[i])) and np.shares_memory(got, out)
        assert not np.delete(out, i, axis=0).any()             # no other row written
    with pytest.raises(ValueError):
        VirtualCoupling(-1.0)


def test_felt_stiffness_bound_is_springs_in_series():
    for kc, ke in ((300.0, 100.0), (1000.0, 1e6), (5.0, 5.0)):
        assert felt_stiffness_bound(kc, ke) == pytest.approx(1.0 / (1.0 / kc + 1.0 / ke), rel=1e-14)
    assert felt_stiffness_bound(400.0, float("inf")) == 400.0


def test_loop_renders_the_series_stiffness_at_rest():
    """Push a single-vertex environment (k_env) through the coupling (k_c) and hold: the felt
    stiffness |F| / depth settles to k_c k_env / (k_c + k_env)."""
    kc, ke = 300.0, 200.0
    env = LinearMassSpringModel(np.zeros((1, 3)), np.array([[ke]]), mass=0.002, damping=0.5)
    dev = load_device("desktop")
    depth = 0.004
    tr = push([0.0, 0.0, 0.0005], [0, 0, -1], depth + 0.0005, 0.1, 0.9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop = ServoLoop(env, dev, tr, VirtualCoupling(kc), normals=np.array([[0, 0, 1.0]]))
    r = loop.run_simulated(1000)
    felt = r.force[-1, 2] / depth
    tol = dev.force_resolution_N / depth + kc * dev.encoder_resolution_m / depth
    assert felt == pytest.approx(felt_stiffness_bound(kc, ke), abs=tol + 1e-3 * felt)
    assert r.contact_displacement[-1, 2] == pytest.approx(-kc * depth / (kc + ke), rel=0.02)

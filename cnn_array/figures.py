"""Figures of a deformation: undeformed and deformed nets from several views, displacement
magnitude as colour with its scale, load and fixed cells marked; the trace of the loaded cells.

``deformation_figure`` draws two rows (undeformed, deformed) of three views (front along -y, side
along +x, top along -z); the deformed net is the rest net plus ``exaggeration`` x u, coloured by
|u| (mm) on the shared colour bar. ``trace_figure`` plots the recorded displacement of the loaded
cells against time, one line per cell and axis. Both write a PNG atomically.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from templates.atomic import atomic_path

__all__ = ["deformation_figure", "trace_figure", "VIEWS"]

#: (title, elevation, azimuth) of the three views, degrees
VIEWS = (("front (looking along +y)", 0.0, -90.0), ("side (looking along -x)", 0.0, 0.0),
         ("top (looking down)", 90.0, -90.0))


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _xyz(a: np.ndarray) -> np.ndarray:
    """(n, 2 or 3) -> (n, 3), z = 0 for planar data."""
    a = np.asarray(a, dtype=np.float64)
    return a if a.shape[1] == 3 else np.column_stack([a, np.zeros(len(a))])


def deformation_figure(path: Path, rest: np.ndarray, faces: np.ndarray, u: np.ndarray, title: str,
                       load_cells=(), load_forces=(), fixed=(), exaggeration: float | None = None) -> float:
    """Draw ``rest`` (n, 2|3) m and ``rest + exaggeration u`` (u (n, 2|3) m) on ``faces``; returns the
    exaggeration used (default: the largest |u| drawn as 15 % of the net's size)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    V, U = _xyz(rest), _xyz(u)
    with np.errstate(over="ignore", invalid="ignore"):
        bad = ~np.isfinite(np.linalg.norm(U, axis=1))        # inf, nan, or too large to square
    if bad.any():                       # a run that diverged: say so, draw those cells at rest
        U = np.where(bad[:, None], 0.0, U)
        title = f"{title}\n{int(bad.sum())} cells with a non-finite displacement (the run diverged) drawn at rest"
    mag = np.linalg.norm(U, axis=1)
    size = float(np.ptp(V, axis=0).max()) or 1.0
    if exaggeration is None:
        exaggeration = 0.15 * size / (mag.max() or 1.0)
    P = V + exaggeration * U
    norm = Normalize(0.0, max(mag.max() * 1e3, 1e-12))
    cmap = plt.get_cmap("viridis")
    face_mag = mag[faces].mean(axis=1) * 1e3
    fixed = np.asarray(fixed, dtype=np.int64)
    lo = np.minimum(V.min(axis=0), P.min(axis=0))
    hi = np.maximum(V.max(axis=0), P.max(axis=0))
    pad = 0.05 * size
    f_xyz = [_xyz(np.atleast_2d(f))[0] for f in load_forces]
    f_top = max((float(np.linalg.norm(f)) for f in f_xyz), default=0.0) or 1.0
    few = len(f_xyz) <= 3                                    # a load spread over many cells: thin arrows
    n_ld = min(len(load_cells), len(f_xyz))
    fig = plt.figure(figsize=(12, 7))
    for row, (pts, coloured) in enumerate(((V, False), (P, True))):
        for col, (name, elev, azim) in enumerate(VIEWS):
            ax = fig.add_subplot(2, 3, 3 * row + col + 1, projection="3d")
            fc = cmap(norm(face_mag)) if coloured else (0.82, 0.82, 0.82, 1.0)
            ax.add_collection3d(Poly3DCollection(pts[faces], facecolors=fc, edgecolors=(0, 0, 0, 0.15),
                                                 linewidths=0.2))
            if fixed.size:
                ax.scatter(*pts[fixed].T, color="k", s=3, depthshade=False)
            if n_ld:                    # all loads in one marker set and one arrow set (a collection each)
                at = pts[np.asarray(load_cells, np.int64)[:n_ld]]
                d = 0.2 * size * np.array(f_xyz[:n_ld]) / f_top  # the largest force 0.2 x the net's size
                ax.scatter(*at.T, color="tab:red", s=30 if few else 6, depthshade=False, zorder=10)
                ax.quiver(*at.T, *d.T, color="tab:red", linewidth=1.8 if few else 0.6, zorder=11)
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
            ax.set_zlim(lo[2] - pad, hi[2] + pad)
            ax.set_box_aspect(np.maximum(hi - lo + 2 * pad, 1e-3 * size))
            ax.view_init(elev=elev, azim=azim)
            ax.set_axis_off()
            ax.set_title(("deformed, " if coloured else "undeformed, ") + name, fontsize=9)
    fig.subplots_adjust(left=0.01, right=0.86, bottom=0.02, top=0.88, wspace=0.0, hspace=0.08)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, cax=fig.add_axes((0.89, 0.25, 0.015, 0.5)), label="|u| (mm)")
    fig.suptitle(f"{title}\ndisplacement drawn x{exaggeration:.3g}; load red (arrows: force, the largest longest), fixed cells "
                 f"black; max |u| {mag.max() * 1e3:.4g} mm", fontsize=10)
    _save(fig, path)
    return float(exaggeration)


TRACE_CELLS_DRAWN = 3      # a load spread over many cells: only its largest cells are drawn


def trace_figure(path: Path, t: np.ndarray, u: np.ndarray, cells, title: str, weights=None) -> None:
    """Plot the trace ``u`` (rows, L, n_cells) m of ``cells`` against ``t`` (rows,) s: all of them,
    or, when there are more than ``TRACE_CELLS_DRAWN``, the ones with the largest ``weights`` (the
    load's |force| per cell; the first on a tie), the title saying how many of how many."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cells = list(cells)
    picked = range(len(cells))
    if len(cells) > TRACE_CELLS_DRAWN:
        w = np.ones(len(cells)) if weights is None else np.asarray(weights, dtype=np.float64)
        picked = sorted(np.argsort(-w, kind="stable")[:TRACE_CELLS_DRAWN])
        title = f"{title} ({TRACE_CELLS_DRAWN} largest of {len(cells)})"
    fig, ax = plt.subplots(figsize=(7, 4))
    axes = "xyz"
    for k, j in enumerate(picked):
        c = cells[j]
        for p in range(u.shape[1]):
            ax.plot(t * 1e3, u[:, p, j] * 1e3, color=f"C{p}", ls=("-", "--", ":", "-.")[k % 4],
                    label=f"cell {c}, u{axes[p] if u.shape[1] <= 3 else p}")
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("displacement (mm)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)

"""plot_map: PNG figures of a map file, the radius map (paper Fig. 4) and its cover (Fig. 5)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from prrr_planner.core.maps.map_file import load_map
from prrr_planner.core.maps.orientation_map import OrientationMap
from prrr_planner.resources import default_map


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("plot_map needs matplotlib: pip install matplotlib") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_radius(m, out: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 5.4), constrained_layout=True)
    shown = np.where(m.domain, m.radius, np.nan)
    mesh = ax.pcolormesh(m.x, m.y, shown.T, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="maximal radius ρ_o [m]")
    ax.set(xlabel="workspace x-axis [m]", ylabel="workspace y-axis [m]", aspect="equal",
           title=f"Radius map, r = {m.redundancy}, δ = {m.delta} m, ε = {m.epsilon}")
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_cover(m, out: Path) -> Path:
    plt = _pyplot()
    from matplotlib.collections import EllipseCollection
    fig, ax = plt.subplots(figsize=(6.4, 5.4), constrained_layout=True)
    ax.pcolormesh(m.x, m.y, np.where(m.domain, 1.0, np.nan).T, shading="nearest", cmap="Greys",
                  vmin=0, vmax=4)
    pts = m.points(m.cover)
    rho = m.radius[m.cover[:, 0], m.cover[:, 1]]
    discs = EllipseCollection(2 * rho, 2 * rho, np.zeros_like(rho), units="xy", offsets=pts,
                              offset_transform=ax.transData, facecolors="none",
                              edgecolors="tab:blue", linewidths=0.4)
    ax.add_collection(discs)
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color="tab:red")
    ax.set(xlabel="workspace x-axis [m]", ylabel="workspace y-axis [m]", aspect="equal",
           xlim=(m.x[0], m.x[-1]), ylim=(m.y[0], m.y[-1]),
           title=f"Workspace cover: {len(m.cover)} optimization points (r = {m.redundancy})")
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def plot_orientation(m, out: Path, phis=(-0.8, -0.4, 0.0, 0.4, 0.8)) -> Path:
    """Fig. 4 for an orientation map: ρ_o over (x, y) at several slices φ (nearest slice shown).

    The centres of the ball cover (Alg. 2 over (x, y, φ)) on each shown slice are drawn in red.
    """
    plt = _pyplot()
    ks = sorted({int(np.argmin(np.abs(m.phi - p))) for p in phis})
    fig, axes = plt.subplots(1, len(ks), figsize=(3.3 * len(ks), 3.6), constrained_layout=True, squeeze=False)
    vmax = float(m.radius.max(initial=0.0)) or 1.0
    mesh = None
    for ax, k in zip(axes[0], ks):
        shown = np.where(m.domain[k], m.radius[k], np.nan)
        mesh = ax.pcolormesh(m.x, m.y, shown.T, shading="nearest", cmap="viridis", vmin=0, vmax=vmax)
        here = m.cover[m.cover[:, 0] == k]          # cover balls centred on this slice
        ax.plot(m.x[here[:, 1]], m.y[here[:, 2]], ".", color="red", ms=1.5)
        ax.set(xlabel="x [m]", aspect="equal", title=f"φ = {m.phi[k]:+.3f} rad, {len(here)} ball centres")
    axes[0][0].set_ylabel("y [m]")
    fig.colorbar(mesh, ax=axes[0].tolist(), label="ρ_o in (x, y, L·φ) [m]", shrink=0.8)
    fig.suptitle(f"Orientation radius map, r = {m.redundancy}, δ = {m.delta} m, Δφ = {np.rad2deg(m.phi_step):.1f}°, "
                 f"ε = {m.epsilon}; cover {len(m.cover)} balls")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="plot_map", description=__doc__)
    p.add_argument("map", nargs="?", default=None, help="map .npz (default: shipped r = 3 map)")
    p.add_argument("--out-dir", default="docs", help="directory for the PNGs (docs)")
    args = p.parse_args(argv)
    path = args.map or str(default_map(3))
    try:
        m = load_map(path)
    except ValueError as exc:
        print(f"plot_map: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if isinstance(m, OrientationMap):
        print(f"wrote {plot_orientation(m, out / f'orientation_map_r{m.redundancy}.png')}")
        return 0
    for f in (plot_radius(m, out / f"radius_map_r{m.redundancy}.png"),
              plot_cover(m, out / f"cover_r{m.redundancy}.png")):
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

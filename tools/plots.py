"""The project's figures: repertoires and transferability maps (thesis Figs. 3.4 and 3.10), recovery curves.

Every function writes a PNG with matplotlib's Agg backend (no display needed) and creates the folder.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learning.ite import Recovery
from learning.metrics import ROI_HALF_ANGLE, ROI_MAX_ARC
from learning.repertoire import Repertoire
from learning.t_resilience import TResilienceResult
from learning.tasks import desired_yaw


def figure(ncols: int = 1, width: float = 7.0, height: float = 6.0, nrows: int = 1) -> tuple[Any, list[Any]]:
    """A figure of ``nrows`` x ``ncols`` axes, each ``width`` x ``height`` inches, listed row by row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False)
    return fig, list(axes.ravel())


def _roi_outline(ax: Any) -> None:
    """The region of interest: the +-60 degree lines and the arcs of curvilinear abscissa 0.6 m."""
    for side in (1.0, -1.0):
        psi = np.linspace(-ROI_HALF_ANGLE, ROI_HALF_ANGLE, 60)
        chord = ROI_MAX_ARC * np.where(np.abs(psi) > 1e-9, np.sin(np.abs(psi)) / np.maximum(np.abs(psi), 1e-9), 1.0)
        x, y = side * chord * np.cos(psi), chord * np.sin(psi)
        ax.plot(np.r_[0, x, 0], np.r_[0, y, 0], color="0.6", lw=0.8, zorder=0)


def save(fig: Any, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (creating its folder) and free it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def draw_repertoire(ax: Any, rep: Repertoire, length: float = 0.03, title: str | None = None) -> None:
    """Endpoints as dots, the final orientation as a solid line, the desired one dashed (Fig. 3.4)."""
    e, yaw = rep.endpoints, rep.yaw
    beta = desired_yaw(e) if len(e) else np.zeros(0)
    for angle, style in ((beta, dict(color="0.55", ls="--", lw=0.7)), (yaw, dict(color="C0", lw=0.9))):
        dx, dy = length * np.cos(angle), length * np.sin(angle)
        segs = np.stack([np.column_stack([e[:, 0], e[:, 1]]), np.column_stack([e[:, 0] + dx, e[:, 1] + dy])], axis=1)
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segs, linestyles=style.get("ls", "-"), colors=style["color"],
                                         linewidths=style["lw"]))
    ax.scatter(e[:, 0], e[:, 1], s=5, color="k", zorder=3)
    _roi_outline(ax)
    ax.set_aspect("equal")
    ax.set_xlim(-0.8, 0.8)
    ax.set_ylim(-0.6, 0.6)
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    s = rep.summary()
    ax.set_title(title or f"{s['controllers']} controllers, sparseness {s['sparseness_cm']:.2f} cm, "
                          f"orientation error {s['orientation_error_deg']:.2f} deg", fontsize=9)


def plot_repertoire(rep: Repertoire, path: str | Path, title: str | None = None) -> None:
    fig, (ax,) = figure()
    draw_repertoire(ax, rep, title=title)
    save(fig, path)


def transferability_image(rep: Repertoire, step: float = 0.01, radius: float = 0.05,
                          extent: tuple[float, float, float, float] = (-0.8, 0.8, -0.6, 0.6)) -> np.ndarray:
    """For each point of a ``step`` grid, the predicted sim-to-real error (m) of the nearest controller
    within ``radius`` (NaN beyond), as the thesis' transferability map (Fig. 3.10, centre)."""
    from scipy.spatial import cKDTree

    xs = np.arange(extent[0], extent[1] + step / 2, step)
    ys = np.arange(extent[2], extent[3] + step / 2, step)
    gx, gy = np.meshgrid(xs, ys)
    img = np.full(gx.shape, np.nan)
    if len(rep):
        d, i = cKDTree(rep.endpoints).query(np.column_stack([gx.ravel(), gy.ravel()]))
        vals = -rep.transferability[i]
        vals[d > radius] = np.nan
        img = vals.reshape(gx.shape)
    return img


def plot_transferability_map(rep: Repertoire, path: str | Path) -> None:
    extent = (-0.8, 0.8, -0.6, 0.6)
    fig, (ax,) = figure()
    img = transferability_image(rep, extent=extent)
    finite = img[np.isfinite(img)]
    vmax = max(0.3, float(np.nanpercentile(finite, 95))) if finite.size else 0.3
    im = ax.imshow(img, origin="lower", extent=extent, cmap="magma", vmin=0.0, vmax=vmax)
    fig.colorbar(im, ax=ax, label="predicted |E_sim - E_real| (m)")
    tr = rep.transfers
    if len(tr.get("simulated", [])):
        ax.scatter(tr["simulated"][:, 0], tr["simulated"][:, 1], marker="s", s=14, facecolors="none",
                   edgecolors="c", label="transferred (simulated endpoint)")
        ax.legend(loc="lower right", fontsize=8)
    _roi_outline(ax)
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    n_ok = int(np.sum(rep.transferability > -0.15)) if len(rep) else 0
    ax.set_title(f"transferability map: {n_ok} of {len(rep)} controllers predicted within 15 cm", fontsize=9)
    save(fig, path)


def plot_recovery(res: TResilienceResult, path: str | Path, title: str = "") -> None:
    fig, (ax,) = figure(1, 6.0, 4.0)
    n = np.arange(1, len(res.tests) + 1)
    ax.plot(n, [t.measured for t in res.tests], "o", ms=4, label="measured on the robot")
    ax.plot(n, [t.simulated for t in res.tests], "x", ms=4, label="self-model")
    ax.plot(n, res.best_so_far(), "-", label="best so far")
    ax.set_xlabel("test on the robot")
    ax.set_ylabel("forward displacement (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    save(fig, path)


def plot_recoveries(results: Sequence[Recovery], path: str | Path, title: str = "",
                    oracle: float | None = None, ylabel: str = "performance",
                    references: dict[str, float] | None = None) -> Path:
    """Measured score per trial and best so far, one line per run; the oracle (and any other reference
    level, e.g. the undamaged gait on the damaged robot) as horizontal lines."""
    from matplotlib.ticker import MaxNLocator

    fig, (ax,) = figure(1, 7.0, 4.0)
    for i, res in enumerate(results):
        t = [r.trial for r in res.trials]
        measured = np.array([np.nan if r.measured is None else r.measured for r in res.trials])
        best = np.fmax.accumulate(measured)
        color = f"C{i % 10}"
        single = len(results) == 1
        ax.plot(t, measured, "o", color=color, alpha=0.6, markersize=4, label="measured" if single else None)
        ax.plot(t, best, "-", color=color, drawstyle="steps-post", label="best so far" if single else f"run {i}")
        ax.plot(t, [r.predicted for r in res.trials], "x", color=color, alpha=0.5, markersize=5,
                label="predicted" if single else None)
    if oracle is not None and math.isfinite(oracle):
        ax.axhline(oracle, ls="--", color="k", label="oracle")
    for i, (name, level) in enumerate((references or {}).items()):
        if math.isfinite(level):
            ax.axhline(level, ls=":", color=f"C{(i + 3) % 10}", label=name)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title or "IT&E recovery (o measured, x predicted)")
    ax.legend(fontsize=7, loc="lower right")
    return save(fig, path)


def plot_camera_targets(image: np.ndarray, targets: np.ndarray, reached: Sequence[Any], success: Sequence[bool],
                        tolerance: float, path: str | Path, title: str = "") -> Path:
    """The camera's view with each target (a circle of the tolerance's radius, numbered) and where the best
    trial put the marker (a cross joined to its target; none when no trial saw it)."""
    height, width = image.shape[:2]
    fig, (ax,) = figure(1, 7.0, 7.0 * height / width + 0.6)
    ax.imshow(image)
    for i, (target, point, ok) in enumerate(zip(np.asarray(targets, dtype=float), reached, success, strict=True)):
        color = "tab:green" if ok else "tab:red"
        ax.add_patch(_circle(target, tolerance, color))
        ax.annotate(str(i + 1), target, xytext=(4, -4), textcoords="offset points", fontsize=7, color=color)
        if point is not None:
            ax.plot([target[0], point[0]], [target[1], point[1]], color=color, lw=0.8)
            ax.plot(point[0], point[1], "x", color=color, ms=5)
    ax.set_xlim(0, width - 1)
    ax.set_ylim(height - 1, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    return save(fig, path)


def _circle(centre: np.ndarray, radius: float, color: str) -> Any:
    from matplotlib.patches import Circle

    return Circle((float(centre[0]), float(centre[1])), radius, fill=False, color=color, lw=1.0)


def grouped_boxes(ax: Any, names: Sequence[str], series: dict[str, list[np.ndarray]]) -> None:
    """One box per series at each of ``names``, side by side, with a legend of the series."""
    width = 0.8 / len(series)
    for k, (label, data) in enumerate(series.items()):
        positions = np.arange(len(names)) + (k - (len(series) - 1) / 2) * width
        parts = ax.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True, manage_ticks=False,
                           medianprops={"color": "black"})
        for box in parts["boxes"]:
            box.set_facecolor(f"C{k}")
            box.set_alpha(0.6)
        ax.plot([], [], color=f"C{k}", lw=6, alpha=0.6, label=label)
    crowded = sum(len(name) for name in names) > 80  # long names side by side overlap: slant them
    ax.set_xticks(np.arange(len(names)), names, rotation=45 if crowded else 0, ha="right" if crowded else "center")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, ncol=2)

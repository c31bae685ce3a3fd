"""The protocol report's figures, drawn from its document (``tools.protocol_analysis``) and runs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learning.stats import finite
from tools.plots import figure, grouped_boxes, save
from tools.protocol import METHODS
from tools.protocol_analysis import (
    ALL,
    DAMAGED,
    MEASURES,
    METHOD_NAMES,
    THESIS_ARM,
    THESIS_MAPS,
    THESIS_TRIALS,
    method_best,
    ratio,
)


def _evaluations_label(x: float, _: Any = None) -> str:
    """An axis tick of evaluations: 0, 500k, 20M."""
    return f"{x / 1e6:g}M" if abs(x) >= 1e6 else f"{x / 1000:g}k" if x else "0"


def plot_curves(doc: dict[str, Any], path: Path) -> None:
    """Coverage, QD-score and best elite against evaluations: the median over seeds and the range."""
    fig, axes = figure(3, 4.2, 3.6)
    for variation, curves in doc["curves"].items():
        if not curves:
            continue
        length = min(len(c["evaluations"]) for c in curves)
        x = np.asarray(curves[0]["evaluations"][:length])
        for ax, key, scale in zip(axes, MEASURES, (100.0, 1.0, 1.0), strict=True):
            y = scale * np.asarray([c[key][:length] for c in curves], dtype=float)
            (line,) = ax.plot(x, np.median(y, axis=0), label=f"{variation} ({len(curves)} seeds)")
            ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.2)
    reaching = doc["protocol"]["reaches"]
    for ax, title in zip(axes, ("coverage (%)", "QD-score", "best elite" if reaching else "best elite (m in 5 s)"),
                         strict=True):
        ax.set_xlabel("evaluations")
        ax.xaxis.set_major_formatter(_evaluations_label)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    if not reaching:
        axes[0].axhline(100 * THESIS_MAPS["coverage"], color="0.5", ls="--", label="thesis (40 M evaluations)")
        axes[2].axhspan(*THESIS_MAPS["best_m"], color="0.8", alpha=0.5, label="thesis (40 M evaluations)")
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=8)
    save(fig, path, dpi=110)


def plot_trials(runs: list[dict[str, Any]], order: Sequence[str], path: Path, thesis_stars: bool = True) -> None:
    """IT&E trials per condition as box plots (the thesis' Fig. 4.9c), the thesis' median as a star."""
    names = [c for c in order if c not in (DAMAGED, ALL)]
    fig, axes = figure(1, max(6.5, 0.75 * len(names)), 3.8)
    ax = axes[0]
    data = [[r["methods"]["ite"]["trials"] for r in runs if r["condition"] == c] for c in names]
    ax.boxplot(data)
    ax.set_xticks(np.arange(1, len(names) + 1), names, rotation=0 if len(names) <= 8 else 45, ha="center"
                  if len(names) <= 8 else "right")
    highest = max([max(d) for d in data if d], default=1)
    if thesis_stars:
        label = "thesis' median (C2-C5: over the five damage conditions)"
        for i, name in enumerate(names, start=1):
            thesis = THESIS_TRIALS.get(name.split(":")[0], THESIS_TRIALS[DAMAGED])
            ax.plot([i], [thesis[0]], marker="*", color="goldenrod", ms=11, ls="none", label=label)
            label = None
        highest = max(highest, THESIS_TRIALS[DAMAGED][0])
        ax.legend(fontsize=8, loc="upper left")
    ax.set_ylabel("IT&E trials")
    ax.grid(alpha=0.3, axis="y")
    ax.set_ylim(0, highest + 3)  # room for the legend above the boxes
    save(fig, path, dpi=110)


def plot_successes(doc: dict[str, Any], path: Path) -> None:
    """Each method's success rate per condition, with its exact 95% interval (a reaching robot)."""
    a = doc["adaptation"]
    names = [c for c in a["order"] if c != ALL]
    fig, axes = figure(1, max(9.0, 0.8 * len(names)), 4.0)
    ax = axes[0]
    width = 0.8 / len(METHODS)
    for k, method in enumerate(METHODS):
        rows = [a["conditions"][c] for c in names]
        rate = np.asarray([100 * r[method]["successes"] / r["runs"] for r in rows])
        low = rate - np.asarray([100 * r[method]["ci"][0] for r in rows])
        high = np.asarray([100 * r[method]["ci"][1] for r in rows]) - rate
        ax.bar(np.arange(len(names)) + (k - (len(METHODS) - 1) / 2) * width, rate, width * 0.9,
               yerr=[low, high], capsize=2, color=f"C{k}", alpha=0.7, label=METHOD_NAMES[method])
    oracle = [100 * a["conditions"][c]["oracle"]["successes"] / a["conditions"][c]["runs"] for c in names]
    ax.hlines(oracle, np.arange(len(names)) - 0.45, np.arange(len(names)) + 0.45, colors="0.25", linestyles="--",
              lw=1, label="estimated oracle")
    ax.set_xticks(np.arange(len(names)), names, rotation=45, ha="right")
    ax.set_ylabel(f"% of runs within {THESIS_ARM['success_cm']:g} cm")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, ncol=2)
    save(fig, path, dpi=110)


def plot_performance(runs: list[dict[str, Any]], order: Sequence[str], path: Path) -> None:
    """Each method's performance as % of the oracle, per condition, as grouped box plots."""
    fig, axes = figure(1, 9.0, 4.0)
    names = [c for c in order if c != DAMAGED]
    grouped_boxes(axes[0], names, {METHOD_NAMES[m]: [100 * finite([ratio(method_best(r, m), r["oracle"]["best"]) for r
                                                                     in runs if r["condition"] == c]) for c in names]
                                    for m in METHODS})
    axes[0].set_ylabel("% of the oracle")
    save(fig, path, dpi=110)


def plot_sources(runs: list[dict[str, Any]], path: Path, reaching: bool = False) -> None:
    """IT&E's performance per condition from each source's maps, as grouped box plots."""
    fig, axes = figure(1, 9.0, 4.0)
    names = list(dict.fromkeys(r["condition"] for r in runs))
    sources = list(dict.fromkeys(r["source"] for r in runs))
    scale = -100.0 if reaching else 1.0
    grouped_boxes(axes[0], names, {source: [scale * finite([method_best(r, "ite") for r in runs if r["condition"] == c
                                                             and r["source"] == source]) for c in names]
                                   for source in sources})
    axes[0].set_ylabel("IT&E: distance to the target (cm)" if reaching else "IT&E: forward displacement in 5 s (m)")
    save(fig, path, dpi=110)


def plot_base(runs: list[dict[str, Any]], base: list[dict[str, Any]], path: Path, names: tuple[str, str],
              reaching: bool = False) -> None:
    """IT&E's performance per condition here and in the base protocol (the reference source's runs), the
    boxes labelled with the two protocols' ``names``."""
    fig, axes = figure(1, 9.0, 4.0)
    source = runs[0]["source"]
    conditions = list(dict.fromkeys(r["condition"] for r in runs if r["source"] == source))
    scale = -100.0 if reaching else 1.0
    grouped_boxes(axes[0], conditions, {label: [scale * finite([method_best(r, "ite") for r in group if
                                                                r["condition"] == c and r["source"] == source])
                                                for c in conditions]
                                        for label, group in zip(names, (runs, base), strict=True)})
    axes[0].set_title(f"IT&E from the {source} maps", fontsize=10)
    axes[0].set_ylabel("distance to the target (cm)" if reaching else "forward displacement in 5 s (m)")
    save(fig, path, dpi=110)

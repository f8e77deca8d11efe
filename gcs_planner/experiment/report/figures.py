"""The report's figures: Fig. 8 (SFDRP), Fig. 9 (the best paths of New_6/12/18), Fig. 10 (New_6's
population study), as PNG files (matplotlib, no display)."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gcs_planner.evaluation import Preferences, Problem, select_final
from gcs_planner.experiment import sfdrp
from gcs_planner.experiment.design import FIG10_POPULATIONS, fig10_label
from gcs_planner.experiment.report.statistics import Record, Results

FIG9_STYLE = {"New_6": ("*-", "tab:red"), "New_12": ("D-", "tab:blue"),
              "New_18": ("o-", "tab:green")}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@contextlib.contextmanager
def figure(path: Path, title: str, panels: int,
           panel_in: tuple[float, float]) -> Iterator[tuple[Any, list[Any]]]:
    """A figure of ``panels`` axes, up to 3 a row, each ``panel_in`` inches (w, h): yields
    (pyplot, the axes), then titles the figure, turns off the unused axes and saves it to
    ``path``."""
    plt = _pyplot()
    cols = max(1, min(panels, 3))
    rows = max(1, (panels + cols - 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(panel_in[0] * cols, panel_in[1] * rows),
                             squeeze=False)
    flat = list(axes.flat)
    try:
        yield plt, flat[:panels]
        for ax in flat[panels:]:
            ax.axis("off")
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)


def plot_sfdrp(matrices: Mapping[str, sfdrp.Matrix], path: Path) -> None:
    """Fig. 8: per scenario, white = the Y-axis planner is better, grey = equivalent, black =
    worse than the X-axis planner."""
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["black", "0.6", "white"])
    with figure(path, "Fig. 8: SFDRP, Y-axis planner vs X-axis planner (white better, grey "
                "equivalent, black worse)", len(matrices), (4.2, 4.0)) as (_, axes):
        for ax, (name, m) in zip(axes, matrices.items(), strict=True):
            ax.imshow(m.verdict + 1, cmap=cmap, vmin=0, vmax=2)
            k = len(m.labels)
            ax.set_xticks(range(k), [str(i + 1) for i in range(k)])
            ax.set_yticks(range(k), [f"{lab} {i + 1}" for i, lab in enumerate(m.labels)])
            ax.set_xticks(np.arange(-0.5, k), minor=True)
            ax.set_yticks(np.arange(-0.5, k), minor=True)
            ax.grid(which="minor", color="0.3", linewidth=0.5)
            ax.tick_params(which="minor", length=0)
            ax.set_title(name)


def best_record(records: Sequence[Record], prefs: Preferences) -> Record | None:
    """The best final path of a planner's runs by SPEC §2.11's rule (successes first)."""
    if not records:
        return None
    metrics = np.array([r["metrics"] for r in records], dtype=np.float64)
    return records[select_final(metrics, prefs)]


def plot_paths(results: Results, path: Path) -> None:
    """Fig. 9: the best paths of New_6/12/18 per scenario over the terrain and the zones."""
    scen = results.scenarios
    with figure(path, "Fig. 9: best paths of New_6 (*), New_12 (diamond), New_18 (o); missile "
                "(red) and radar (orange) zones", len(scen), (4.6, 4.4)) as (_, axes):
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        for ax, s in zip(axes, scen, strict=True):
            problem = Problem.from_scenario(s)
            (x0, x1), (y0, y1) = problem.bounds[0], problem.bounds[1]
            gx, gy = np.meshgrid(np.linspace(x0, x1, 160), np.linspace(y0, y1, 160))
            ax.contourf(gx, gy, problem.ground(np.stack([gx, gy, gx * 0], axis=-1)),
                        levels=14, cmap="Greys", alpha=0.55)
            m = problem.n_missiles
            for zones, colour, width in ((slice(m, None), "orange", 0.6),
                                         (slice(0, m), "darkred", 0.9)):
                circles = [Circle((c[0], c[1]), r) for c, r in
                           zip(problem.threat_centre[zones], problem.threat_radius[zones],
                               strict=True)]
                ax.add_collection(PatchCollection(circles, facecolor="none", edgecolor=colour,
                                                  linewidth=width))
            for label, (style, colour) in FIG9_STYLE.items():
                rec = best_record(results.records(label, s.name), Preferences.from_scenario(s))
                if rec is None:
                    continue
                p = np.array(rec["path"])
                tag = "" if rec["success"] else " (no success)"
                ax.plot(p[:, 0], p[:, 1], style, color=colour, markersize=5, linewidth=1.1,
                        label=f"{label}{tag}")
            ax.plot(*problem.start[:2], "ks", markersize=6)
            ax.plot(*problem.goal[:2], "k^", markersize=6)
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            ax.set_aspect("equal")
            ax.set_title(s.name)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7, loc="lower right")


def plot_population(results: Results, path: Path) -> None:
    """Fig. 10: G_t, ET and SR of New_6 with N_p = 6..14 per scenario."""
    scen = results.scenarios
    x = [len(s.missiles) for s in scen]
    with figure(path, "Fig. 10: New_6 with N_p = 6, 8, 10, 12, 14", 3,
                (14 / 3, 4)) as (_, axes):
        for n in FIG10_POPULATIONS:
            st = [results.stats(fig10_label(n), s.name) for s in scen]
            values: list[list[float]] = [
                [math.nan if v.gt is None else v.gt for v in st],
                [math.nan if v.et_s is None else v.et_s for v in st],
                [math.nan if v.sr_pct is None else v.sr_pct for v in st],
            ]
            for ax, ys in zip(axes, values, strict=True):
                ax.plot(range(len(x)), ys, "o-", label=f"N_p = {n}")
        for ax, title in zip(axes, ("(a) mean G_t", "(b) mean ET (s)", "(c) SR (%)"),
                             strict=True):
            ax.set_xticks(range(len(x)), [str(v) for v in x])
            ax.set_xlabel("missiles")
            ax.set_title(title)
            ax.grid(alpha=0.3)
        axes[2].legend(fontsize=8)

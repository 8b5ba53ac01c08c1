"""PNG figures of frequency-domain predictions (matplotlib, non-interactive backend)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def _save(fig, path: Path) -> Path:
    """Lay out, write ``fig`` as a 110 dpi PNG to ``path``, close it and return ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_frf(prediction, path: Path, title: str = "") -> Path:
    """Contact-force FRF moduli |H_P| [N/m] and vehicle DOF FRFs vs route frequency [rad/m]."""
    plt = _pyplot()
    resp = prediction.response
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for j in range(resp.contact_force.shape[1]):
        ax1.loglog(resp.route_frequency, np.abs(resp.contact_force[:, j]), label=f"wheel {j}")
    ax1.set_ylabel("|H_P| [N/m]")
    ax1.legend(fontsize=8)
    ax1.grid(True, which="both", alpha=0.3)
    for k, label in enumerate(resp.vehicle_labels):
        ax2.loglog(resp.route_frequency, np.abs(resp.vehicle[:, k]), label=label)
    ax2.set_xlabel("route frequency Omega [rad/m]")
    ax2.set_ylabel("|H| [m/m or rad/m]")
    ax2.legend(fontsize=7, ncol=2)
    ax2.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or "Frequency response functions")
    return _save(fig, path)


def plot_psd(prediction, path: Path, title: str = "") -> Path:
    """Contact-force PSDs S_P [N²/(rad/m)] and the irregularity PSD G [m²/(rad/m)]."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for w in prediction.wheels:
        ax.loglog(prediction.route_frequency, prediction.psd[:, w.wheel],
                  label=f"wheel {w.wheel}: sigma_P = {w.std:.1f} N")
    ax.set_xlabel("route frequency Omega [rad/m]")
    ax.set_ylabel("S_P [N^2/(rad/m)]")
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    ax2.loglog(prediction.route_frequency, prediction.irregularity_psd, "k:", label="G (right)")
    ax2.set_ylabel("G [m^2/(rad/m)]")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=8)
    ax.set_title(title or "Contact-force PSD")
    return _save(fig, path)


def plot_sweep(key: str, values: Sequence[float], sigma: np.ndarray, path: Path,
               title: str = "") -> Path:
    """sigma_P [N] of each wheel against the swept value (log x-axis for decade sweeps)."""
    plt = _pyplot()
    values = np.asarray(values, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for j in range(sigma.shape[1]):
        ax.plot(values, sigma[:, j], "o-", label=f"wheel {j}")
    if values.min() > 0 and values.max() / values.min() >= 100:
        ax.set_xscale("log")
    ax.set_xlabel(key)
    ax.set_ylabel("sigma_P [N]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"sigma_P vs {key}")
    return _save(fig, path)


def _wheel_colors(n: int) -> list:
    plt = _pyplot()
    cmap = plt.get_cmap("tab10")
    return [cmap(j % 10) for j in range(n)]


def plot_sigma_series(xlabel: str, series: Sequence, path: Path, title: str = "",
                      ylabel: str = "σ_P [N]") -> Path:
    """Measured σ_P [N] against a swept value, one line per series with its 95 % CI band and
    its frequency-domain prediction (dashed, where given); with predictions, a lower panel
    shows ``σ_MC / σ_pred - 1`` [%] with the CI as error bars. The legend sits below the
    panels, so the axes keep their width whatever the labels.

    ``series``: objects with ``label`` (str) and (n,) arrays ``x``, ``estimate``, ``low``,
    ``high``, ``predicted`` [N] (NaN: no prediction at that point). The legend names each
    series by colour, and the line styles once (solid: Monte Carlo, dashed: prediction)."""
    plt = _pyplot()
    from matplotlib.lines import Line2D

    has_pred = any(np.isfinite(np.asarray(s.predicted, dtype=float)).any() for s in series)
    n_leg = len(series) + 2
    wide = max((len(s.label) for s in series), default=0) > 55
    legend_h = 0.22 * (n_leg if wide else math.ceil(n_leg / 2)) + 0.3
    heights = [3.2] + ([1.5] if has_pred else []) + [legend_h]
    n_lines = title.count("\n") + 1
    fig, axes = plt.subplots(len(heights), 1, figsize=(7.5, sum(heights) + 0.4 * n_lines + 0.6),
                             gridspec_kw={"height_ratios": heights})
    ax, leg_ax = axes[0], axes[-1]
    ax2 = axes[1] if has_pred else None
    colors = _wheel_colors(len(series))
    all_x = np.concatenate([np.asarray(s.x, dtype=float) for s in series])
    span = float(all_x.max() - all_x.min()) if all_x.size else 0.0
    for k, (s, color) in enumerate(zip(series, colors, strict=True)):
        x = np.asarray(s.x, dtype=float)
        est, lo, hi, pred = (np.asarray(a, dtype=float)
                             for a in (s.estimate, s.low, s.high, s.predicted))
        ax.fill_between(x, lo, hi, color=color, alpha=0.22, lw=0)
        ax.plot(x, est, "o-", color=color, ms=4, lw=1.3, label=s.label)
        if np.isfinite(pred).any():
            ax.plot(x, pred, "--", color=color, lw=1.3)
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = 100 * (est / pred - 1)
                err = 100 * np.vstack([est - lo, hi - est]) / pred
            shift = 0.006 * span * (k - (len(series) - 1) / 2)
            ax2.errorbar(x + shift, rel, yerr=err, fmt="o", color=color, ms=3, capsize=2)
    if all_x.size and all_x.min() > 0 and all_x.max() / all_x.min() >= 100:
        ax.set_xscale("log")
        if ax2 is not None:
            ax2.set_xscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    if ax2 is not None:
        ax2.sharex(ax)
        ax2.axhline(0.0, color="k", lw=1)
        ax2.set_ylabel("MC / prediction − 1 [%]")
        ax2.grid(True, which="both", alpha=0.3)
        ax2.set_xlabel(xlabel)
    else:
        ax.set_xlabel(xlabel)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color="k", marker="o", ms=4, lw=1.3))
    labels.append("Monte Carlo (band: 95 % CI)")
    if has_pred:
        handles.append(Line2D([], [], color="k", ls="--", lw=1.3))
        labels.append("frequency-domain prediction")
    leg_ax.axis("off")
    # two columns where the labels fit in half the figure's width (about 55 characters at
    # this size), one otherwise: a long label ran off both edges
    ncol = 2 if max(map(len, labels)) <= 55 else 1
    leg_ax.legend(handles, labels, fontsize=7, loc="center", ncol=ncol, frameon=False)
    fig.suptitle(title or f"σ_P vs {xlabel}", fontsize=10)
    return _save(fig, path)


def plot_extremes_pdf(maxima: np.ndarray, minima: np.ndarray, static: np.ndarray, path: Path,
                      title: str = "") -> Path:
    """Histograms (as PDFs) of each realisation's largest and smallest contact force [kN]
    over the recording window, per wheel; the static load as a vertical line.
    ``maxima``, ``minima``: (R, n_w) [N]; ``static``: (n_w,) [N]."""
    plt = _pyplot()
    nw = maxima.shape[1]
    fig, axes = plt.subplots(nw, 1, figsize=(7, 2.6 * nw + 0.6), squeeze=False)
    bins = max(10, min(60, int(np.sqrt(maxima.shape[0])) * 2))
    for j, ax in enumerate(axes[:, 0]):
        for data, label, color in ((minima[:, j], "min", "tab:blue"),
                                   (maxima[:, j], "max", "tab:red")):
            data = data[np.isfinite(data)] / 1e3
            if data.size:
                ax.hist(data, bins=bins, density=True, alpha=0.6, color=color,
                        label=f"{label} per realisation (R = {data.size})")
        ax.axvline(static[j] / 1e3, color="k", ls=":", label="static load")
        ax.set_ylabel(f"wheel {j}\nPDF [1/kN]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("contact force P [kN]")
    fig.suptitle(title or "Distribution of the per-realisation extremes")
    return _save(fig, path)


def plot_output_pdfs(outputs: dict[str, np.ndarray], units: dict[str, str], path: Path,
                     title: str = "") -> Path:
    """Histograms (as PDFs) of per-realisation scalar outputs (name -> (R,)), one panel each,
    with the 5 %, 50 % and 95 % quantiles marked; ``units`` by name."""
    plt = _pyplot()
    n = len(outputs)
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.6 * n + 0.6), squeeze=False)
    for ax, (name, data) in zip(axes[:, 0], outputs.items(), strict=True):
        data = np.asarray(data, dtype=float)
        data = data[np.isfinite(data)]
        unit = units.get(name, "")
        scale, shown = (1e3, f"k{unit}") if unit == "N" else (1.0, unit)
        if data.size:
            ax.hist(data / scale, bins=max(10, min(60, int(np.sqrt(data.size)) * 2)),
                    density=True, color="tab:purple", alpha=0.7, label=f"R = {data.size}")
            for q, ls in zip(np.quantile(data, [0.05, 0.5, 0.95]) / scale, (":", "-", ":"),
                             strict=True):
                ax.axvline(q, color="k", ls=ls, lw=1)
        ax.set_xlabel(f"{name} [{shown}]  (lines: 5, 50, 95 % quantiles)")
        ax.set_ylabel(f"PDF [1/{shown}]" if shown not in ("", "1") else "PDF")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title or "Per-realisation outputs")
    return _save(fig, path)


def plot_histories(time: np.ndarray, force: np.ndarray, static: np.ndarray, warmup_time: float,
                   path: Path, title: str = "") -> Path:
    """Kept contact-force time histories [kN] against time [s], one panel per wheel and a
    line per kept realisation; the warm-up (not in the statistics) is shaded.
    ``force``: (H, n, n_w) [N]; ``time``: (n,) [s]; ``static``: (n_w,) [N]."""
    plt = _pyplot()
    H, _, nw = force.shape
    fig, axes = plt.subplots(nw, 1, figsize=(8, 2.4 * nw + 0.8), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        for h in range(H):
            ax.plot(time, force[h, :, j] / 1e3, lw=0.7, alpha=0.85, label=f"realisation {h}")
        ax.axhline(static[j] / 1e3, color="k", ls=":", lw=1, label="static load")
        ax.axvspan(time[0] if time.size else 0.0, warmup_time, color="0.85", zorder=0,
                   label="warm-up (not recorded)")
        ax.set_ylabel(f"wheel {j}\nP [kN]")
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    keep = min(len(handles), 8)
    axes[0, 0].legend(handles[:keep - 2] + handles[-2:], labels[:keep - 2] + labels[-2:],
                      fontsize=7, ncol=3, loc="upper right")
    axes[-1, 0].set_xlabel("time t [s]")
    fig.suptitle(title or "Kept contact-force histories")
    return _save(fig, path)


def plot_history_psd(route_frequency: np.ndarray, measured: np.ndarray,
                     predicted_frequency: np.ndarray | None, predicted: np.ndarray | None,
                     path: Path, title: str = "", band: tuple[float, float] | None = None,
                     ) -> Path:
    """Contact-force PSDs S_P [N²/(rad/m)] against route frequency Omega [rad/m]: the Welch
    estimate from the kept histories (``measured`` (n, n_w)) and the frequency-domain
    prediction over it (``predicted`` (m, n_w) on ``predicted_frequency``), per wheel."""
    plt = _pyplot()
    nw = measured.shape[1]
    colors = _wheel_colors(nw)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    sel = route_frequency > 0
    if band is not None:
        sel &= (route_frequency >= band[0]) & (route_frequency <= band[1])
    for j in range(nw):
        ax.loglog(route_frequency[sel], measured[sel, j], color=colors[j], lw=1, alpha=0.8,
                  label=f"wheel {j}: from kept histories (Welch)")
        if predicted is not None:
            ax.loglog(predicted_frequency, predicted[:, j], "--", color=colors[j], lw=1.8,
                      label=f"wheel {j}: prediction")
    ax.set_xlabel("route frequency Omega [rad/m]")
    ax.set_ylabel("S_P [N^2/(rad/m)]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Contact-force PSD: histories vs prediction")
    return _save(fig, path)


def plot_force_pdf(samples: np.ndarray, static: np.ndarray, sigma: np.ndarray,
                   predicted: np.ndarray | None, path: Path, title: str = "") -> Path:
    """PDF (histogram) of the contact force [kN] over the recording window of the kept
    histories, per wheel, with the Gaussian of the pooled Monte Carlo sigma_P and, where
    given, of the predicted one. ``samples``: list-like of (n_j,) [N] per wheel;
    ``static``, ``sigma``, ``predicted``: (n_w,) [N]."""
    plt = _pyplot()
    nw = len(samples)
    fig, axes = plt.subplots(nw, 1, figsize=(7, 2.6 * nw + 0.6), squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        x = np.asarray(samples[j], dtype=float)
        x = x[np.isfinite(x)] / 1e3
        if x.size:
            ax.hist(x, bins=60, density=True, color="0.6", alpha=0.8,
                    label=f"kept histories ({x.size} samples)")
        lo, hi = (ax.get_xlim() if x.size else (static[j] / 1e3 - 1, static[j] / 1e3 + 1))
        grid = np.linspace(lo, hi, 400)
        for s, style, color, lw, label in (
                (sigma[j], "-", "tab:red", 2.5, "Gaussian, MC sigma_P"),
                (None if predicted is None else predicted[j], "--", "k", 1.2,
                 "Gaussian, predicted sigma_P")):
            if s is not None and np.isfinite(s) and s > 0:
                sk = s / 1e3
                ax.plot(grid, np.exp(-0.5 * ((grid - static[j] / 1e3) / sk) ** 2)
                        / (sk * np.sqrt(2 * np.pi)), style, color=color, lw=lw,
                        label=f"{label} = {s:.0f} N")
        ax.set_ylabel(f"wheel {j}\nPDF [1/kN]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("contact force P [kN]")
    fig.suptitle(title or "PDF of the contact force")
    return _save(fig, path)


def plot_output_sweep(key: str, series: dict[str, list[dict]], units: dict[str, str],
                      path: Path, title: str = "") -> Path:
    """Per-realisation outputs (e.g. ``impact_factor``) against a swept value, one panel per
    output, one line per group of cases that share every other swept value (thesis Figs
    7.2-7.3 style): the mean as points and line, the 5-95 % quantile range as a band and
    the min-max range as a lighter band (single-realisation cases, e.g. a smooth track,
    show as a line of points without bands).

    ``series``: output name -> list of groups, each a mapping with ``label`` (str), ``x``
    (n,) swept values, and (n,) arrays ``mean``, ``q05``, ``q95``, ``min``, ``max`` and
    ``n`` (realisations per point). ``units``: output name -> unit string ("1" for
    ratios)."""
    plt = _pyplot()
    names = list(series)
    n_groups = max(len(g) for g in series.values())
    legend_h = 0.19 * (n_groups + 1) + 0.2
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(9, 3.0 * len(names) + legend_h + 0.8),
                             squeeze=False,
                             gridspec_kw={"height_ratios": [3.0] * len(names) + [legend_h]})
    leg_ax = axes[-1, 0]
    axes = axes[:-1]
    for row, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
        groups = series[name]
        colors = _wheel_colors(len(groups))
        for g, color in zip(groups, colors, strict=True):
            x = np.asarray(g["x"], dtype=float)
            order = np.argsort(x)
            x = x[order]
            a = {k: np.asarray(g[k], dtype=float)[order]
                 for k in ("mean", "q05", "q95", "min", "max", "n")}
            many = a["n"] > 1
            if many.any():
                ax.fill_between(x, np.where(many, a["min"], a["mean"]),
                                np.where(many, a["max"], a["mean"]), color=color, alpha=0.12,
                                lw=0)
                ax.fill_between(x, np.where(many, a["q05"], a["mean"]),
                                np.where(many, a["q95"], a["mean"]), color=color, alpha=0.3,
                                lw=0)
            nmax = int(a["n"].max()) if a["n"].size else 0
            label = g["label"] + (f" (R <= {nmax})" if nmax > 1 else "")
            ax.plot(x, a["mean"], "o-", color=color, ms=4, lw=1.2, label=label)
        unit = units.get(name, "")
        ax.set_ylabel(f"{name}" + (f" [{unit}]" if unit not in ("", "1") else " [-]"))
        ax.grid(True, alpha=0.3)
        if row:
            ax.sharex(axes[0, 0])
        else:  # one legend below the panels (the groups are the same in each)
            handles, labels = ax.get_legend_handles_labels()
    leg_ax.axis("off")
    leg_ax.legend(handles, labels, fontsize=7, loc="center", ncol=1, frameon=False,
                  title="points: mean; bands: 5-95 % quantiles and min-max over realisations",
                  title_fontsize=7)
    axes[-1, 0].set_xlabel(key)
    fig.suptitle(title or f"Per-realisation outputs vs {key}")
    return _save(fig, path)


def plot_impact_factor_distributions(panels: list[dict], path: Path, title: str = "") -> Path:
    """Distribution of the per-realisation impact factor per case (thesis Fig 7.7 style):
    one panel per configuration (bridge, train, speed), a histogram (as a PDF) of each
    random-profile case with the normal PDF of its mean and standard deviation (the thesis
    assumed normality), and the smooth-track value as a vertical line.

    ``panels``: list of mappings with ``title`` (str), ``smooth`` (float or None) and
    ``cases``: list of ``(label, values (R,))``."""
    plt = _pyplot()
    n = max(1, len(panels))
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.3 * rows + 0.6),
                             squeeze=False)
    for ax, panel in zip(axes.ravel(), panels, strict=False):
        colors = _wheel_colors(len(panel["cases"]))
        for (label, data), color in zip(panel["cases"], colors, strict=True):
            data = np.asarray(data, dtype=float)
            data = data[np.isfinite(data)]
            if not data.size:
                continue
            ax.hist(data, bins=max(5, min(30, int(np.sqrt(data.size)) * 2)), density=True,
                    color=color, alpha=0.45, label=f"{label} (R = {data.size})")
            if data.size > 1 and np.std(data, ddof=1) > 0:
                m, s = float(np.mean(data)), float(np.std(data, ddof=1))
                grid = np.linspace(m - 4 * s, m + 4 * s, 300)
                ax.plot(grid, np.exp(-0.5 * ((grid - m) / s) ** 2) / (s * np.sqrt(2 * np.pi)),
                        color=color, lw=1.5, label=f"normal: mean {m:.4f}, std {s:.4f}")
        if panel.get("smooth") is not None:
            ax.axvline(panel["smooth"], color="k", ls="--", lw=1.2,
                       label=f"smooth track {panel['smooth']:.4f}")
        ax.set_title(panel["title"], fontsize=9)
        ax.set_xlabel("impact factor [-]")
        ax.set_ylabel("PDF")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6.5)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    fig.suptitle(title or "Impact factor distributions")
    return _save(fig, path)


def plot_phase_peaks(curves: dict[str, tuple[np.ndarray, np.ndarray]], bay: float,
                     path: Path, title: str = "") -> Path:
    """Peak contact force of the flatted wheel against where the flat first meets the rail
    in the sleeper bay (thesis §6.3.2), one line per case.

    ``curves``: label -> (phase [m] past the sleeper, (n,); peak / static [-], (n,)).
    ``bay``: sleeper spacing [m] (the x range; sleepers at 0 and ``bay``)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for (label, (x, y)), color in zip(curves.items(), _wheel_colors(len(curves)), strict=True):
        order = np.argsort(x)
        ax.plot(np.asarray(x)[order], np.asarray(y)[order], "o-", color=color, label=label)
    for s in (0.0, bay):
        ax.axvline(s, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel("first contact of the flat past a sleeper [m]")
    ax.set_ylabel("peak contact force / static [-]")
    ax.set_xlim(-0.02 * bay, 1.02 * bay)
    ax.set_title(title or "wheel-flat impact vs position in the bay")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)

#!/usr/bin/env python3
"""Figures of the chutelab validation report, drawn with matplotlib from summary.json.

Usage: report_figures.py SUMMARY_JSON OUT_DIR

Writes fig2.png (top view of the last DEM snapshot coloured by streamwise velocity), fig3.png
and fig4.png (streamwise and spanwise surface velocity across the width at the stations, one
panel per rotation rate: symbols experiment, lines DEM, dashed and dotted the peers' runs of
other codes when the summary has them), fig5.png (centreline bed height along
the chute) and shift.png (the streamwise-shift search), in the layout of Shirsath et al. 2015;
and one figure per qualitative finding of the paper (finding1.png to finding3.png): the numbers
that decide it, experiment and DEM with k standard errors, under the paper's statement.
"""
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 90


def panels(n):
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.8 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


PEER_STYLES = ["--", ":", "-."]


def peer_rates(summary, rpm):
    """(name, linestyle, the peer's rate entry) of every peer run at this rate."""
    out = []
    for k, peer in enumerate(summary.get("peers", [])):
        for rate in peer["rates"]:
            if rate["rpm"] == rpm:
                out.append((peer["name"], PEER_STYLES[k % len(PEER_STYLES)], rate))
    return out


def lines_title(summary, what):
    names = [f"{PEER_STYLES[k % len(PEER_STYLES)]} {p['name']}"
             for k, p in enumerate(summary.get("peers", []))]
    if not names:
        return f"lines DEM, symbols {what}"
    return f"lines: — chutelab DEM, {', '.join(names)}\nsymbols: {what}"


def profiles(summary, key, ylabel, out):
    rates = summary["rates"]
    k = summary["options"]["k_sigma"]
    fig, axes = panels(len(rates))
    for ax, rate in zip(axes, rates):
        for i, st in enumerate(rate["stations"]):
            s = st[key]
            colour = f"C{i % 10}"
            label = f"z = {st['z_m']:g} m"
            x = 100 * np.asarray(s["coord_m"])
            if len(x) == 0:
                ax.plot([], [], color=colour, label=label + " (no data)")
                continue
            ax.errorbar(x, s["exp"], yerr=k * np.asarray(s["exp_se"]), fmt="o", ms=3.5,
                        color=colour, mfc="none", capsize=1.5, lw=0.8)
            ax.plot(x, s["dem"], "-", color=colour, label=label)
            for _, style, peer in peer_rates(summary, rate["rpm"]):
                p = peer["stations"][i][key]
                ax.plot(100 * np.asarray(p["coord_m"]), p["dem"], style, color=colour, lw=1)
        ax.set_title(f"{rate['rpm']:g} rpm")
        ax.set_xlabel("x (cm)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, title=lines_title(summary, "exp."), title_fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def bed(summary, out):
    fig, ax = plt.subplots(figsize=(7, 4.2))
    k = summary["options"]["k_sigma"]
    for i, rate in enumerate(summary["rates"]):
        s = rate["bed_height"]
        colour = f"C{i % 10}"
        z = np.asarray(s["coord_m"])
        if len(z) == 0:
            ax.plot([], [], color=colour, label=f"{rate['rpm']:g} rpm (no data)")
            continue
        ax.errorbar(z, 1000 * np.asarray(s["exp"]), yerr=1000 * k * np.asarray(s["exp_se"]),
                    fmt="s", ms=3.5, mfc="none", color=colour, capsize=1.5, lw=0.8)
        ax.plot(z, 1000 * np.asarray(s["dem"]), "-", color=colour, label=f"{rate['rpm']:g} rpm")
        for _, style, peer in peer_rates(summary, rate["rpm"]):
            p = peer["bed_height"]
            ax.plot(p["coord_m"], 1000 * np.asarray(p["dem"]), style, color=colour, lw=1)
    o = summary["options"]
    ax.set_title(f"bed height, band {100 * o['band_centre_m']:g} ± {50 * o['band_width_m']:g} cm")
    ax.set_xlabel("z (m)")
    ax.set_ylabel("bed height (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title=lines_title(summary, "PTV"), title_fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def snapshots(summary, out):
    import h5py

    rates = summary["rates"]
    shift = summary["alignment"]["shift_m"]
    fig, axes = plt.subplots(len(rates), 1, figsize=(9, 2.4 * len(rates) + 0.6), squeeze=False,
                             constrained_layout=True)
    last = None
    data = []
    for rate in rates:
        group = rate["snapshot"]["group"]
        if not group:
            data.append(None)
            continue
        with h5py.File(rate["inputs"]["dem"], "r") as f:
            data.append((f[group]["position"][...], f[group]["velocity"][...],
                         f[group]["radius"][...]))
    speeds = [d[1][:, 2] for d in data if d is not None and len(d[0])]
    vmin = min((s.min() for s in speeds), default=0)  # one colour scale for every rate
    vmax = max((s.max() for s in speeds), default=1)
    for ax, rate, snap in zip(axes[:, 0], rates, data):
        ax.set_title(f"{rate['rpm']:g} rpm, DEM t = {rate['snapshot']['time_s']:.3g} s", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("z (m)")
        ax.set_ylabel("x (m)")
        if snap is None:
            ax.text(0.5, 0.5, "no snapshot in the run file", transform=ax.transAxes, ha="center")
            continue
        p, v, r = snap
        if len(p) == 0:
            ax.text(0.5, 0.5, "empty snapshot", transform=ax.transAxes, ha="center")
            continue
        order = np.argsort(p[:, 1])  # highest drawn last: the view from above
        p, v, r = p[order], v[order], r[order]
        size = (2 * r / 3e-3) ** 2 * 4
        last = ax.scatter(p[:, 2] - shift, p[:, 0], c=v[:, 2], s=size, cmap="jet",
                          vmin=vmin, vmax=vmax, linewidths=0)
    if last is not None:
        fig.colorbar(last, ax=axes[:, 0].tolist(), label="streamwise velocity (m/s)", shrink=0.9)
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def shift(summary, out):
    a = summary["alignment"]
    s, m = np.asarray(a["search_shift_m"]), np.asarray(a["search_mismatch"], dtype=float)
    if len(s) == 0:
        return
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ok = m >= 0
    ax.plot(1000 * s[ok], m[ok], "-", color="C0")
    ax.axvline(1000 * a["shift_m"], color="C3", ls="--", label=f"shift {1000 * a['shift_m']:.2f} mm")
    ax.set_xlabel("shift (mm)")
    ax.set_ylabel("normalised mismatch")
    ax.set_yscale("symlog", linthresh=1e-6)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def finding_panel(summary, name, out, draw):
    """One figure per finding: the paper's statement as title, our two verdicts below it."""
    q = next(q for q in summary["qualitative"] if q["name"] == name)
    fig, ax = plt.subplots(figsize=(6.4, 3.9))
    draw(ax, summary["options"]["k_sigma"])
    ax.set_title(f"Paper: {q['finding']}", fontsize=8.5, wrap=True)
    ax.text(0.01, 0.98, f"experiment: {q['experiment']}\nDEM: {q['dem']}", transform=ax.transAxes,
            va="top", fontsize=8, bbox=dict(facecolor="white", alpha=0.8, lw=0.5))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower right")
    else:
        ax.text(0.5, 0.5, "no rotating rate", transform=ax.transAxes, ha="center")
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)


def rise_then_fall(summary, ax, k):
    for i, rate in enumerate(r for r in summary["rates"] if r["rpm"] != 0):
        z = [st["z_m"] for st in rate["stations"]]
        colour = f"C{i % 10}"
        ax.errorbar(z, rate["max_spanwise_exp"], yerr=k * np.asarray(rate["max_spanwise_exp_se"]),
                    fmt="o", mfc="none", color=colour, capsize=2, label=f"{rate['rpm']:g} rpm exp.")
        ax.errorbar(z, rate["max_spanwise_dem"], yerr=k * np.asarray(rate["max_spanwise_dem_se"]),
                    fmt="-", color=colour, capsize=2, label=f"{rate['rpm']:g} rpm DEM")
    ax.set_xlabel("station z (m)")
    ax.set_ylabel("max |spanwise velocity| (m/s)")


def against_rate(summary, key, scale, ylabel):
    def draw(ax, k):
        rates = summary["rates"]
        rpm = [r["rpm"] for r in rates]
        for side, style in (("exp", "o"), ("dem", "s-")):
            if key == "max_spanwise":
                # The largest over the stations, with the error of the station where it is.
                pairs = [max(zip(r[f"max_spanwise_{side}"], r[f"max_spanwise_{side}_se"]),
                             default=(0, 0)) for r in rates]
                value, se = [p[0] for p in pairs], [p[1] for p in pairs]
            else:
                value = [r[f"centre_bed_{side}_m"] for r in rates]
                se = [r[f"centre_bed_{side}_se_m"] for r in rates]
            ax.errorbar(rpm, scale * np.asarray(value), yerr=scale * k * np.asarray(se), fmt=style,
                        mfc="none", capsize=2, label="experiment" if side == "exp" else "DEM")
        ax.set_xlabel("rotation rate (rpm)")
        ax.set_ylabel(ylabel)
    return draw


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    summary = json.loads(Path(sys.argv[1]).read_text())
    out = Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    snapshots(summary, out / "fig2.png")
    profiles(summary, "streamwise", "streamwise velocity (m/s)", out / "fig3.png")
    profiles(summary, "spanwise", "spanwise velocity (m/s)", out / "fig4.png")
    bed(summary, out / "fig5.png")
    shift(summary, out / "shift.png")
    finding_panel(summary, "spanwise_rise_then_fall", out / "finding1.png",
                  lambda ax, k: rise_then_fall(summary, ax, k))
    finding_panel(summary, "spanwise_max_grows_with_rate", out / "finding2.png",
                  against_rate(summary, "max_spanwise", 1, "max |spanwise velocity| (m/s)"))
    finding_panel(summary, "centre_bed_falls_with_rate", out / "finding3.png",
                  against_rate(summary, "centre_bed", 1000, "centre bed height (mm)"))


if __name__ == "__main__":
    main()

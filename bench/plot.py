#!/usr/bin/python3
"""Plots irvol-bench --json output.

One device: throughput against grid size per kernel variant, with the ceiling the device's copy bandwidth allows
for each storage (copy bytes/s divided by the bytes a cell update moves).

Several devices (a file from `irvol-bench --devices ...`): the devices side by side, one group of bars per case of
the main sweep and one colour per device; the upper panel is M cell updates/s (log scale, each bar labelled
with its speed against the first device), the lower one each row's roofline fraction against that device's own
copy bandwidth.

Usage: bench/plot.py bench.json [out.png]   (numpy and matplotlib only: Debian's python3-matplotlib)
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_one(data, out):
    series = {}
    for r in data["results"]:
        if "cost_vs_one_light" in r:  # the light-count sweep, plotted by grid only once
            continue
        key = (r["kernel"], r["neighbours"], r["storage"], r["visibility"])
        series.setdefault(key, []).append((r["grid"][0], r["cell_updates_per_s"], r["bytes_per_cell_update"]))

    fig, ax = plt.subplots(figsize=(9, 6))
    ceilings = {}
    for key, points in sorted(series.items()):
        points.sort()
        if len(points) < 2:
            continue
        kernel, neighbours, storage, visibility = key
        label = f"{kernel} {neighbours} {storage}" + (" +visibility" if visibility else "")
        ax.plot([p[0] for p in points], [p[1] for p in points], marker="o", label=label)
        ceilings[(storage, visibility)] = points[0][2]
    for (storage, visibility), bytes_per_cell in sorted(ceilings.items()):
        ceiling = data["copy_bytes_per_s"] / bytes_per_cell
        ax.axhline(ceiling, linestyle="--", color="grey")
        ax.text(ax.get_xlim()[0], ceiling, f" copy-bandwidth ceiling, {storage}{' +vis' if visibility else ''} "
                f"({bytes_per_cell:.0f} B/cell update)", va="bottom", fontsize=8, color="grey")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("grid size N (N^3 cells)")
    ax.set_ylabel("cell updates per second")
    ax.set_title(f"irvol-bench on {data['device']} (copy {data['copy_gb_per_s']:.1f} GB/s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)


def case_name(r):
    x, y, z = r["grid"]
    grid = f"{x}^3" if x == y == z else f"{x}x{y}x{z}"
    return f"{r['kernel']}/{r['neighbours']}/{r['storage']}{'+vis' if r['visibility'] else ''} {grid}"


def plot_devices(data, out):
    sections = data["devices"]
    # Cases in the order the first device that has them ran them; per case, per device, the row or None.
    order, rows = [], {}
    for d, s in enumerate(sections):
        for r in s.get("results", []):
            if "cost_vs_one_light" in r:
                continue
            name = case_name(r)
            if name not in rows:
                order.append(name)
                rows[name] = [None] * len(sections)
            rows[name][d] = r
    if not order:
        raise SystemExit("plot.py: no device has results")

    def figure(field):
        return np.array([[np.nan if rows[c][d] is None else rows[c][d][field] for d in range(len(sections))]
                         for c in order])

    rate = figure("cell_updates_per_s") / 1e6
    roofline = figure("roofline_fraction")
    x = np.arange(len(order))
    width = 0.8 / len(sections)
    colours = plt.get_cmap("tab10").colors
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(max(10, 0.28 * len(order) * len(sections) + 3), 9),
                                      sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    for d, s in enumerate(sections):
        offset = x - 0.4 + width * (d + 0.5)
        label = f"{s.get('selection', d)}: {s.get('device', '?')} ({s.get('platform', '?')}"
        label += f", failed: {s['error']})" if "error" in s else f", copy {s['copy_gb_per_s']:.1f} GB/s)"
        colour = colours[d % len(colours)]
        top.bar(offset, rate[:, d], width, color=colour, label=label)
        bottom.bar(offset, roofline[:, d], width, color=colour)
        if d == 0:
            continue
        for c in range(len(order)):
            if np.isfinite(rate[c, d]) and np.isfinite(rate[c, 0]):
                top.annotate(f"{rate[c, d] / rate[c, 0]:.2g}x", (offset[c], rate[c, d]), xytext=(0, 2),
                             textcoords="offset points", ha="center", va="bottom", fontsize=6, rotation=90)
    top.set_yscale("log")
    top.set_ylabel("M cell updates / s (log)")
    first = sections[0].get("selection", "0")
    fig.suptitle(f"irvol-bench{' --quick' if data.get('quick') else ''}{' --smoke' if data.get('smoke') else ''}: "
                 f"devices side by side (bar labels: speed against {first})")
    top.grid(True, axis="y", which="both", alpha=0.3)
    top.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0, 1.01), frameon=False)
    top.margins(y=0.15)
    bottom.set_ylabel("roofline fraction\n(of the device's own copy)")
    bottom.set_ylim(0, max(1.0, float(np.nanmax(roofline)) * 1.05))
    bottom.axhline(1.0, color="grey", linestyle="--", linewidth=0.8)
    bottom.grid(True, axis="y", alpha=0.3)
    bottom.set_xticks(x)
    bottom.set_xticklabels(order, rotation=60, ha="right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100, bbox_inches="tight")


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        data = json.load(f)
    out = sys.argv[2] if len(sys.argv) > 2 else sys.argv[1].rsplit(".", 1)[0] + ".png"
    if "devices" in data:
        plot_devices(data, out)
    else:
        plot_one(data, out)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

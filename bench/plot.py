#!/usr/bin/env python3
"""Plots irvol-bench --json output: throughput against grid size per kernel variant, with the ceiling the
device's copy bandwidth allows for each storage (copy bytes/s divided by the bytes a cell update moves).

Usage: bench/plot.py bench.json [out.png]   (Debian: python3-matplotlib)
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        data = json.load(f)
    out = sys.argv[2] if len(sys.argv) > 2 else sys.argv[1].rsplit(".", 1)[0] + ".png"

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
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

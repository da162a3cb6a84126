#!/usr/bin/env python3
"""Reads irvol-bench --json output and checks it against irvol's performance goals (docs/performance.md), one line per goal.

Usage: bench/check.py bench.json [--roofline F]

--roofline is the fraction of the copy bandwidth the contribution kernel (6 neighbours, float, the largest grid)
must reach: 0.6 on the 2-core PoCL machine, 0.8 on an H100. Exits 1 when a goal is missed or a figure is
missing, 0 when all are met. Speed is checked here, from a benchmark run, never in the tests.

A file from `irvol-bench --devices ...` holds one section per device (`devices`); each is checked against the
same goals, under a line naming the device, and a device whose run failed counts as a missed goal.
"""
import argparse
import json
import sys

RESULT_FIELDS = ("kernel", "neighbours", "storage", "visibility", "grid", "lights", "updates", "seconds",
                 "cell_updates_per_s", "bytes_per_cell_update", "roofline_fraction")
TOP_FIELDS = ("device", "driver", "compute_units", "copy_gb_per_s", "results", "references")


def headline(results, storage, size):
    """The main sweep's contribution/6 row without visibility at size^3 (not a light-count sweep row)."""
    for r in results:
        if (r["kernel"] == "contribution" and r["neighbours"] == 6 and r["storage"] == storage
                and not r["visibility"] and r["grid"] == [size, size, size] and "cost_vs_one_light" not in r):
            return r
    return None


def check(data, roofline):
    """Prints each goal for one device's figures (a single-device file, or one section); returns the misses."""
    failures = 0

    def report(ok, what, measured, goal):
        nonlocal failures
        failures += 0 if ok else 1
        print(f"{'ok  ' if ok else 'MISS'} {what}: {measured} (goal: {goal})")

    missing = [k for k in TOP_FIELDS if k not in data]
    for i, r in enumerate(data.get("results", [])):
        missing += [f"results[{i}].{k}" for k in RESULT_FIELDS if k not in r]
    report(not missing, "every figure present", "missing " + ", ".join(missing[:8]) if missing else "yes", "all")
    if missing:
        return failures

    results = data["results"]
    sizes = sorted({r["grid"][0] for r in results if headline(results, "float", r["grid"][0]) is r})
    largest = sizes[-1]
    float_big = headline(results, "float", largest)
    half_big = headline(results, "half", largest)
    report(float_big["roofline_fraction"] >= roofline,
           f"contribution/6/float {largest}^3 roofline fraction", f"{float_big['roofline_fraction']:.3f}",
           f">= {roofline}")
    # Half against float from the interleaved size sweep where the JSON has it (both timed side by side).
    swept = {(r["grid"][0], r["storage"]): r["cell_updates_per_s"] for r in data.get("size_sweep", [])}
    if (largest, "float") in swept and (largest, "half") in swept:
        ratio = swept[(largest, "half")] / swept[(largest, "float")]
        report(ratio > 1.0, f"half against float at {largest}^3 (interleaved size sweep)", f"{ratio:.2f}x", "> 1x")
    elif half_big is not None:
        ratio = half_big["cell_updates_per_s"] / float_big["cell_updates_per_s"]
        report(ratio > 1.0, f"half against float at {largest}^3 (main sweep)", f"{ratio:.2f}x", "> 1x")

    for name, goal in (("plain C++ reference", 3.0), ("OpenMP C++", 1.2)):
        peers = [p for p in data["references"] if p["name"] == name and p["grid"][0] == largest]
        if not peers:
            report(False, f"against the {name} at {largest}^3", "missing", f">= {goal}x")
            continue
        speedup = peers[0]["opencl_speedup"]
        report(speedup >= goal, f"against the {name} at {largest}^3", f"{speedup:.2f}x", f">= {goal}x")

    thesis = [t for t in data.get("thesis_workloads", []) if t["grid"] == [128, 64, 128] and t["storage"] == "float"]
    if thesis:
        fps = thesis[0]["frames_per_second"]
        report(fps >= 60, "thesis 128x64x128 x 9 updates (float)", f"{fps:.1f} frames/s", ">= 60")
    else:
        report(False, "thesis 128x64x128 x 9 updates (float)", "missing", ">= 60")

    sweep = {r["lights"]: r["cost_vs_one_light"] for r in data.get("light_sweep", [])}
    if 4096 in sweep:
        report(sweep[4096] <= 1.05, "4096 lights against one", f"{sweep[4096]:.3f}x", "<= 1.05x")
    else:
        report(False, "4096 lights against one", "missing", "<= 1.05x")

    # The interleaved size sweep where the JSON has one (its sizes are timed side by side), else the main sweep.
    interleaved = {r["grid"][0]: r["cell_updates_per_s"] for r in data.get("size_sweep", [])
                   if 64 <= r["grid"][0] <= 256 and r["storage"] == "float"}
    rates = interleaved or {s: headline(results, "float", s)["cell_updates_per_s"] for s in sizes if 64 <= s <= 256}
    if len(rates) >= 2:
        spread = max(rates.values()) / min(rates.values())
        listed = ", ".join(f"{s}^3 {v / 1e6:.0f}" for s, v in sorted(rates.items()))
        source = "interleaved size sweep" if interleaved else "main sweep"
        report(spread <= 1.2, f"cost per cell, 64^3 to 256^3 (float, {source})", f"{listed} M/s: spread {spread:.2f}x",
               "<= 1.2x")
    else:
        report(False, "cost per cell, 64^3 to 256^3 (float)", "missing", "<= 1.2x")

    return failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json")
    parser.add_argument("--roofline", type=float, default=0.6)
    args = parser.parse_args()
    with open(args.json) as f:
        data = json.load(f)

    if "devices" not in data:
        failures = check(data, args.roofline)
        print(f"{failures} goal(s) missed" if failures else "all goals met")
        return 1 if failures else 0

    total = 0
    for i, section in enumerate(data["devices"]):
        if i:
            print()
        name = f"device {section.get('selection', i)}: {section.get('device', '?')} ({section.get('platform', '?')})"
        print(name)
        if "error" in section:
            print(f"MISS the run: failed: {section['error']}")
            failures = 1
        else:
            failures = check(section, args.roofline)
        print(f"{failures} goal(s) missed" if failures else "all goals met")
        total += failures
    if not data["devices"]:
        print("MISS no device sections")
        total = 1
    if len(data["devices"]) > 1:
        print(f"\n{total} goal(s) missed over {len(data['devices'])} devices" if total
              else f"\nall goals met on all {len(data['devices'])} devices")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())

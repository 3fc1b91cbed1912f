#!/usr/bin/env python3
"""Markdown tables for docs/performance.md from the files scripts/perf.sh
writes into OUT (default target/perf): machine.txt, memcpy.txt,
peers_before.txt, peers_after.txt, riskseg.json, streams.json.

Floors use the byte counts of docs/performance.md ("The floor"), as
functions of k and k_max, and the host bandwidth measured by
scripts/memcpy_bw.rs (bytes read plus bytes written per second).
"""
import json
import os
import sys


def stage_bytes(k, k_max, steps=4):
    """Fewest device bytes per pixel each stage moves (docs/performance.md);
    annealing runs `steps` steps per dispatch (riskseg bench's
    anneal_steps_per_dispatch)."""
    dispatches = -(-k_max // steps)
    return {
        # staging read 4, frame 4 and the mask clear 1/8 written (the
        # edge-bit clear only where the width is not a multiple of 4)
        "upload": 4 + 4 + 1 / 8,
        "edges": 4 + 1 / 8,
        # slots 1, frame 4, k prototypes and weights, the previous final
        # state 4 and aux 1 (the deferred weight update); weights 4k, stat 4,
        # aux 1 written
        "classify": 1 + 4 + 4 * k + 4 * k + 4 + 1 + 4 * k + 4 + 1,
        "anneal": dispatches * (4 + 4 + 1 / 8 + 1 / 8 + 4),
        # final state 4, aux 1, mask 1/8; output 4, aux 1 written
        "learn": 4 + 1 + 1 / 8 + 4 + 1,
        "readback": 4 + 4,
    }


def fused_bytes(k):
    return 4 + 4 * k + 8 * k + 4


def ratio(r):
    return f"{r:.1f}×" if r < 10 else f"{r:.0f}×"


def kv(line):
    return dict(p.split("=", 1) for p in line.split() if "=" in p)


def read_kv_lines(path):
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [kv(l) for l in f if "=" in l]


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "target/perf"
    machine = {}
    for d in read_kv_lines(os.path.join(out, "machine.txt")):
        machine.update(d)
    mem = read_kv_lines(os.path.join(out, "memcpy.txt"))
    bw = max(float(m["moved_gbps"]) for m in mem) if mem else float("nan")
    before = read_kv_lines(os.path.join(out, "peers_before.txt"))
    after = read_kv_lines(os.path.join(out, "peers_after.txt"))
    with open(os.path.join(out, "riskseg.json")) as f:
        rs = json.load(f)

    def peer(rows, name, size):
        for r in rows:
            if r.get("peer") == name and r.get("size") == size:
                return float(r["fps"])
        return float("nan")

    # The driver's version matters as much as the device's name (lavapipe
    # of Mesa 22.3 and 25.0 report the same name).
    device = rs[0]["device"] if rs else "?"
    driver = "?"
    try:
        with open(os.path.join(out, "devices.json")) as f:
            driver = next(d["driver"] for d in json.load(f)["devices"] if d["name"] == device)
    except (OSError, StopIteration, KeyError, ValueError):
        pass
    print(f"Measured {machine.get('date', '?')} on {machine.get('cpu', '?')}, "
          f"{machine.get('cores', '?')} cores, {device} ({driver}); "
          f"load average before {machine.get('load_before', '?')}, after {machine.get('load_after', '?')}; "
          f"cpuidle {machine.get('cpuidle', '?')}, guest_halt_poll_ns {machine.get('guest_halt_poll_ns', '?')}; "
          f"commit {machine.get('commit', '?')}; frames of {machine.get('dataset', '?')}.")
    print(f"Host memcpy: " + ", ".join(
        f"{m['threads']} thread(s) {float(m['copied_gbps']):.1f} GB/s copied = {float(m['moved_gbps']):.1f} GB/s moved"
        for m in mem) + f"; floor bandwidth {bw:.1f} GB/s.")
    print()
    print("| size | frames | riskseg fps | MOG2 fps (before / after) | GSOC fps (before / after) | riskseg / MOG2 | B/px |")
    print("|---|---|---|---|---|---|---|")
    for r in rs:
        s = r["size"]
        mb, ma = peer(before, "mog2", s), peer(after, "mog2", s)
        gb, ga = peer(before, "gsoc", s), peer(after, "gsoc", s)
        mog = (mb + ma) / 2
        print(f"| {s} | {r['frames']} | {r['fps']:.1f} | {mb:.1f} / {ma:.1f} | {gb:.1f} / {ga:.1f} | "
              f"{r['fps'] / mog:.2f} | {r['bytes_per_pixel']:.2f} |")
    print()
    stages = ["upload", "edges", "classify", "anneal", "learn", "readback", "total"]
    print("| size | " + " | ".join(stages) + " | end to end ms | overhead ms |")
    print("|---|" + "---|" * (len(stages) + 2))
    for r in rs:
        g = r["gpu_ms"] or {}
        cells = [f"{g[s]:.2f}" if s in g else "-" for s in stages]
        ov = r.get("overhead_ms")
        print(f"| {r['size']} | " + " | ".join(cells) + f" | {r['frame_ms']:.2f} | "
              + (f"{ov:.2f}" if ov is not None else "-") + " |")
    print()
    print(f"Measured over floor ({bw:.1f} GB/s):")
    print()
    print("| size | " + " | ".join(stages[:-1]) + " | all stages | fused ideal |")
    print("|---|" + "---|" * (len(stages) + 1))
    for r in rs:
        g = r["gpu_ms"]
        if not g:
            continue
        npix = r["width"] * r["height"]
        b = stage_bytes(r["k"], r["k_max"], r.get("anneal_steps_per_dispatch", 4))
        cells = []
        for s in stages[:-1]:
            floor = b[s] * npix / (bw * 1e9) * 1e3
            cells.append(f"{g[s]:.2f} / {floor:.3f} = {ratio(g[s] / floor)}")
        total_floor = sum(b.values()) * npix / (bw * 1e9) * 1e3
        fused_floor = fused_bytes(r["k"]) * npix / (bw * 1e9) * 1e3
        cells.append(f"{g['total']:.2f} / {total_floor:.2f} = {ratio(g['total'] / total_floor)}")
        cells.append(f"{r['frame_ms']:.2f} / {fused_floor:.2f} = {ratio(r['frame_ms'] / fused_floor)}")
        print(f"| {r['size']} | " + " | ".join(cells) + " |")
    print()
    path = os.path.join(out, "streams.json")
    if os.path.exists(path):
        with open(path) as f:
            st = json.load(f)
        one = next((r["fps"] for r in st if r["streams"] == 1), float("nan"))
        print("| streams | size | frames per stream | fps in total | fps per stream | total / one stream | GPU ms per stream-frame |")
        print("|---|---|---|---|---|---|---|")
        for r in st:
            g = r["gpu_ms"] or {}
            print(f"| {r['streams']} | {r['size']} | {r['frames']} | {r['fps']:.1f} | {r['fps_per_stream']:.1f} | "
                  f"{r['fps'] / one:.2f} | {g.get('total', float('nan')):.1f} |")


if __name__ == "__main__":
    main()

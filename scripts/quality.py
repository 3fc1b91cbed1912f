#!/usr/bin/env python3
"""Regenerates every number of docs/quality.md in one run on one machine.

    python3 scripts/quality.py [--shared ../shared] [--bgslib [--bgslib-python PY]] [--quick]

(RISKSEG_BIN=PATH uses that binary instead of building one.)

Runs, on each shared CDnet-layout dataset:
  * the OpenCV peers through shared/tools/bgbench.py peers (and BGSLibrary's
    through shared/tools/bgslib_peers.py with --bgslib, set up per its header);
  * riskseg with its default parameters, and the ablation rows below, scored
    by `riskseg eval --json` (CDnet 2014 rules; agrees with bgbench score);
  * the reliability diagram of the default run (`riskseg eval --plot`);
  * on HallAndMonitor, the recall on the abandoned bag's ground-truth pixels
    in the last 50 frames, under conditional and traditional learning;
  * a figure of a few frames (input, p(obstacle), mask) per dataset.
and rewrites the generated part of docs/quality.md (between the GENERATED
markers). Needs numpy and opencv-contrib-python-headless (pip).
"""
import argparse
import datetime
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# RISKSEG_BIN: use an already built binary instead of building target/release/riskseg.
BIN = os.environ.get("RISKSEG_BIN") or os.path.join(ROOT, "target", "release", "riskseg")
DATASETS = [("cdnet-highway", "highway"), ("sbi-hallandmonitor", "HallAndMonitor")]

# (label, --set list). Each ablation changes one thing against the default.
RAW = "default without calibration (raw p)"
ABLATIONS = [
    ("default", []),
    (RAW, ["calibration_a=1", "calibration_b=0"]),
    ("BNN alone (k_max=0, traditional)", ["k_max=0", "learning=traditional"]),
    ("BNN + spatial coherence (traditional)", ["learning=traditional"]),
    ("BNN alone + conditional learning (k_max=0)", ["k_max=0"]),
    ("paper's spatial weights (w_spat=0.4, theta_edge=0.1)", ["w_spat=0.4", "theta_edge=0.1"]),
    ("w_spat=3.2", ["w_spat=3.2"]),
    ("w_spat=12.8", ["w_spat=12.8"]),
    ("theta_edge=0.45", ["theta_edge=0.45"]),
    ("beta=0.1 (paper)", ["beta=0.1"]),
    ("sigma=12.7", ["sigma=12.7"]),
    ("sigma=4", ["sigma=4"]),
    ("novelty c=0.1", ["novelty=0.1"]),
    ("theta_act=0.9 (paper)", ["theta_act=0.9"]),
    ("theta_act=0.02", ["theta_act=0.02"]),
    ("new_weight=w_init (paper)", ["new_weight=w_init"]),
    ("criterion=least_background", ["criterion=least_background"]),
    ("theta_replace=0.65", ["theta_replace=0.65"]),
    ("theta_replace=0.8", ["theta_replace=0.8"]),
    ("bootstrap_frames=20", ["bootstrap_frames=20"]),
    ("bootstrap_frames=23", ["bootstrap_frames=23"]),
    ("bootstrap_frames=27", ["bootstrap_frames=27"]),
    ("bootstrap_frames=30", ["bootstrap_frames=30"]),
    ("bootstrap_frames=50", ["bootstrap_frames=50"]),
    ("bootstrap_frames=1", ["bootstrap_frames=1"]),
    ("t0=0.5 (cooler schedule)", ["t0=0.5"]),
]
# Rows the shaders do not offer, run by the CPU reference pipeline
# (cli/examples/reference_run.rs); its 4-neighborhood row is the shaders' twin
# and must score as the default row does. Not in --quick (minutes each).
REF_BIN = os.path.join(ROOT, "target", "release", "examples", "reference_run")
REFERENCE_ROWS = {
    "4-neighborhood, CPU reference (the default's twin)": ["neighborhood=4"],
    "8-neighborhood (diagonals coupled by the same rule), CPU reference": ["neighborhood=8"],
}
ABLATIONS += list(REFERENCE_ROWS.items())
QUICK = {"default", RAW, "BNN alone (k_max=0, traditional)", "BNN + spatial coherence (traditional)",
         "theta_replace=0.65", "theta_replace=0.8", "w_spat=12.8",
         "bootstrap_frames=20", "bootstrap_frames=27",
         "theta_act=0.02", "criterion=least_background"}


def sh(cmd, **kw):
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def riskseg_run(dataset, out, sets):
    args = [BIN, "run", dataset, "--out", out, "--quiet", "--prob-format", "u16"]
    for s in sets:
        args += ["--set", s]
    sh(args)
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def riskseg_eval(dataset, out, plot=None):
    args = [BIN, "eval", dataset, out, "--json"]
    if plot:
        args += ["--plot", plot]
    return json.loads(sh(args))


def parse_peers(text):
    rows = {}
    for line in text.splitlines():
        kv = dict(re.findall(r"(\w+)=([^\s]+)", line))
        name = kv.get("peer") or kv.get("algo")
        if name and "f_measure" in kv:
            rows[name] = kv
    return rows


def bag_recall(dataset, out):
    """Recall on the bag's ground-truth pixels (x 111-129, y 130-138) in the last 50 frames."""
    import cv2
    import numpy as np

    gts = sorted(f for f in os.listdir(os.path.join(dataset, "groundtruth")) if f.startswith("gt"))
    tp = pos = 0
    for name in gts[-50:]:
        num = re.search(r"(\d+)", name).group(1)
        gt = cv2.imread(os.path.join(dataset, "groundtruth", name), cv2.IMREAD_GRAYSCALE)
        res = cv2.imread(os.path.join(out, f"bin{num}.png"), cv2.IMREAD_GRAYSCALE)
        g = gt[130:139, 111:130] == 255
        r = res[130:139, 111:130] == 255
        tp += int((g & r).sum())
        pos += int(g.sum())
    return tp / pos if pos else float("nan")


def histograms(dataset, out):
    """Counts of the u16 prob values over the scored pixels (CDnet rules:
    temporal ROI, ROI.bmp, ground truth not 85/170): (background, obstacle)."""
    import cv2
    import numpy as np

    first, last = map(int, open(os.path.join(dataset, "temporalROI.txt")).read().split()[:2])
    roi = cv2.imread(os.path.join(dataset, "ROI.bmp"), cv2.IMREAD_GRAYSCALE) > 0
    h0 = np.zeros(65536, np.int64)
    h1 = np.zeros(65536, np.int64)
    for i in range(first, last + 1):
        gt = cv2.imread(os.path.join(dataset, "groundtruth", f"gt{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        prob = cv2.imread(os.path.join(out, f"prob{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        if gt is None or prob is None:
            continue
        scored = roi & (gt != 85) & (gt != 170)
        h0 += np.bincount(prob[scored & (gt <= 50)], minlength=65536)
        h1 += np.bincount(prob[scored & (gt == 255)], minlength=65536)
    return h0, h1


def fit_calibration(hists):
    """(a, b) of p' = sigmoid(a logit(clip(p, 1e-4)) + b) minimizing the mean
    over datasets of the Brier score: a grid, then a pattern search."""
    import numpy as np

    p = np.clip(np.arange(65536) / 65535.0, 1e-4, 1 - 1e-4)
    logit = np.log(p / (1 - p))

    def brier(a, b, h0, h1):
        q = 1 / (1 + np.exp(-(a * logit + b)))
        return float((h0 * q * q + h1 * (1 - q) ** 2).sum() / (h0.sum() + h1.sum()))

    def mean_brier(a, b):
        return sum(brier(a, b, *h) for h in hists) / len(hists)

    best = min((mean_brier(a, b), a, b) for a in np.linspace(0.5, 6, 23) for b in np.linspace(-3, 3, 25))
    o, a, b = best
    da, db = 0.125, 0.125
    while da > 1e-4:
        moved = False
        for sa, sb in ((da, 0), (-da, 0), (0, db), (0, -db)):
            o2 = mean_brier(a + sa, b + sb)
            if o2 < o:
                o, a, b, moved = o2, a + sa, b + sb, True
        if not moved:
            da, db = da / 2, db / 2
    return a, b, [brier(a, b, *h) for h in hists]


def figure(dataset, out, dst, frames):
    import cv2
    import numpy as np

    rows = []
    for f in frames:
        src = [n for n in os.listdir(os.path.join(dataset, "input")) if n.startswith(f"in{f:06d}.")]
        img = cv2.imread(os.path.join(dataset, "input", src[0]))
        prob = cv2.imread(os.path.join(out, f"prob{f:06d}.png"), cv2.IMREAD_GRAYSCALE)
        mask = cv2.imread(os.path.join(out, f"bin{f:06d}.png"), cv2.IMREAD_GRAYSCALE)
        heat = cv2.applyColorMap(prob, cv2.COLORMAP_INFERNO)
        rows.append(np.hstack([img, heat, cv2.cvtColor(mask, cv2.COLOR_GRAY2BGR)]))
    cv2.imwrite(dst, np.vstack(rows))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=os.path.join(ROOT, "..", "shared"))
    ap.add_argument("--bgslib", action="store_true", help="also run BGSLibrary's peers")
    ap.add_argument("--bgslib-python", default="/tmp/bgsvenv/bin/python",
                    help="the interpreter set up per bgslib_peers.py's header")
    ap.add_argument("--quick", action="store_true",
                    help="the default and ten ablations, no CPU-reference rows")
    args = ap.parse_args()
    if not os.environ.get("RISKSEG_BIN"):
        # The command-line tool is the workspace member cli/ (package riskseg-cli).
        sh(["cargo", "build", "--release", "-p", "riskseg-cli", "--bin", "riskseg"], cwd=ROOT)
    if not args.quick:
        # Whichever workspace member holds the example.
        sh(["cargo", "build", "--release", "--workspace", "--example", "reference_run"], cwd=ROOT)
    tmp = tempfile.mkdtemp(prefix="riskseg-quality-")
    devices = json.loads(sh([BIN, "devices", "--json"]))
    picked = next((d for d in devices["devices"] if d.get("index") == devices.get("picked")),
                  devices["devices"][0])
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip() or "?"
    lines = [f"Measured {datetime.date.today()} on {os.cpu_count()} cores, "
             f"device: {picked['name']} ({picked.get('driver', '?')}), commit {commit}; "
             f"regenerate with `python3 scripts/quality.py{' --bgslib' if args.bgslib else ''}`.", ""]
    peers = {}
    for ds, label in DATASETS:
        path = os.path.join(args.shared, "data", ds)
        peers[ds] = parse_peers(sh([sys.executable, os.path.join(args.shared, "tools", "bgbench.py"), "peers", path]))
        if args.bgslib:
            peers[ds].update(parse_peers(sh([args.bgslib_python, os.path.join(args.shared, "tools", "bgslib_peers.py"),
                                             path, "SuBSENSE,PAWCS,LOBSTER,ViBe"])))
    algos = sorted({a for d in peers.values() for a in d})
    lines += ["### Peers and riskseg (F-measure at p(obstacle) >= 0.5; AP; Brier; PWC)", ""]
    lines += ["| dataset | " + " | ".join(algos) + " | riskseg F | riskseg AP | riskseg Brier | riskseg PWC/100 | riskseg fps |",
              "|---|" + "---|" * (len(algos) + 5)]
    results = {}
    hists = {}
    for ds, label in DATASETS:
        path = os.path.join(args.shared, "data", ds)
        for name, sets in ABLATIONS:
            if args.quick and name not in QUICK:
                continue
            out = os.path.join(tmp, ds, re.sub(r"\W+", "_", name))
            if name in REFERENCE_ROWS:
                os.makedirs(out, exist_ok=True)
                sh([REF_BIN, path, out] + sets)
                summ = None
            else:
                summ = riskseg_run(path, out, sets)
            plot = os.path.join(ROOT, "docs", "img", f"reliability-{label}.png") if name == "default" else None
            if plot:
                os.makedirs(os.path.dirname(plot), exist_ok=True)
            ev = riskseg_eval(path, out, plot)
            ev["fps"] = summ["end_to_end"]["fps"] if summ else None
            ev["params"] = summ["params"] if summ else None
            if name == "default":
                first, last = map(int, open(os.path.join(path, "temporalROI.txt")).read().split()[:2])
                pick = [first + (last - first) * i // 4 for i in (1, 2, 3)]
                figure(path, out, os.path.join(ROOT, "docs", "img", f"frames-{label}.png"), pick)
            if ds == "sbi-hallandmonitor":
                ev["bag_recall"] = bag_recall(path, out)
            if name == RAW:
                hists[ds] = histograms(path, out)
            results[(ds, name)] = ev
            shutil.rmtree(out, ignore_errors=True)
        d = results[(ds, "default")]
        cells = [peers[ds].get(a, {}).get("f_measure", "–") for a in algos]
        lines.append(f"| {label} | " + " | ".join(cells) +
                     f" | **{d['f_measure']:.4f}** | {d['average_precision']:.4f} | {d['brier']:.4f} | {d['pwc'] / 100:.4f} | {d['fps']:.1f} |")
    lines += ["", "Peer PWC/100 (the Brier score of a mask): " + "; ".join(
        f"{label}: " + ", ".join(f"{a} {float(v['pwc']) / 100:.4f}" for a, v in sorted(peers[ds].items()) if "pwc" in v)
        for ds, label in DATASETS), ""]
    lines += ["### Ablation (each row changes one thing against the default)", "",
              "| variant | " + " | ".join(f"{l} F | {l} AP | {l} Brier" for _, l in DATASETS) + " | bag recall |",
              "|---|" + "---|" * (3 * len(DATASETS) + 1)]
    for name, _ in ABLATIONS:
        if args.quick and name not in QUICK:
            continue
        cells = []
        for ds, _ in DATASETS:
            r = results[(ds, name)]
            cells += [f"{r['f_measure']:.4f}", f"{r['average_precision']:.4f}", f"{r['brier']:.4f}"]
        cells.append(f"{results[('sbi-hallandmonitor', name)]['bag_recall']:.3f}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "### The abandoned bag (HallAndMonitor, recall on its pixels in the last 50 frames)", "",
              f"- conditional learning (default): {results[('sbi-hallandmonitor', 'default')]['bag_recall']:.3f}",
              f"- traditional learning: {results[('sbi-hallandmonitor', 'BNN + spatial coherence (traditional)')]['bag_recall']:.3f}", ""]
    a, b, briers = fit_calibration([hists[ds] for ds, _ in DATASETS])
    dp = results[(DATASETS[0][0], "default")]["params"]
    lines += ["### Calibration fit", "",
              "Refitted on this run's raw maps (the row \"" + RAW + "\"), minimizing the mean of the "
              "datasets' Brier scores: "
              f"calibration_a = {a:.4f}, calibration_b = {b:.4f} "
              f"(defaults: {dp['calibration_a']}, {dp['calibration_b']}); "
              "Brier with the refitted map: "
              + ", ".join(f"{l} {v:.5f}" for (_, l), v in zip(DATASETS, briers)) + ".", ""]
    doc = os.path.join(ROOT, "docs", "quality.md")
    text = open(doc).read()
    begin, end = "<!-- GENERATED BEGIN -->", "<!-- GENERATED END -->"
    head, rest = text.split(begin)
    _, tail = rest.split(end)
    open(doc, "w").write(head + begin + "\n" + "\n".join(lines) + "\n" + end + tail)
    print("\n".join(lines))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()

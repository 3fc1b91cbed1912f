#!/usr/bin/env bash
# Where lavapipe's JIT code of the hottest kernel spends its samples
# (docs/performance.md, "Measured over floor"): runs `riskseg bench` on
# highway frames, samples it for 4 s with `perf record -e cpu-clock -p`,
# takes the largest run of 64 KB pages with samples (the annealing kernel
# at 1920x1080; RANK=1 the next largest, classification's with learning's
# and edges' code at 1920x1080 and 320x240), reads those instructions back
# from the running process with gdb, and prints the share of samples per
# kind of instruction (moves to and from memory apart, 64-bit stores
# apart), three sums: the texel gathers' instructions, the 64-bit stores,
# and the short loops (the per-lane loops of llvmpipe's stores and
# atomics), and the hottest loop of 61 to 2,999 instructions if it holds
# over 5 % of the samples. Needs perf, gdb and permission to trace (root).
# DATASET (highway) and OUT (target/perf, where jit.data, jit_ips.txt and
# jit_dis.txt go) as for scripts/perf.sh.
#
#   scripts/jit_profile.sh [BIN=target/release/riskseg] [SIZE=1920x1080]
#   RANK=1 FRAMES=6000 scripts/jit_profile.sh target/release/riskseg 320x240
#   FUNCS=1 SLEEP=40 scripts/jit_profile.sh   # each kernel's share instead
# (FRAMES, default 600: enough to outlast the 19 s of loading and sampling.)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-target/release/riskseg}
SIZE=${2:-1920x1080}
DATASET=${DATASET:-../shared/data/cdnet-highway}
OUT=${OUT:-target/perf}
mkdir -p "$OUT"
"$BIN" bench "$DATASET" --size "$SIZE" --frames "${FRAMES:-600}" --warmup 20 >/dev/null 2>&1 &
bench=$!
trap 'kill $bench 2>/dev/null || true' EXIT
sleep "${SLEEP:-15}" # frames loaded, measured pass running (1920x1080 on a slow VM: 40)
perf record -e cpu-clock -p "$bench" -o "$OUT/jit.data" sleep 4 >/dev/null 2>&1
perf script -i "$OUT/jit.data" -F ip 2>/dev/null | awk '{print $1}' >"$OUT/jit_ips.txt"
if [ -n "${FUNCS:-}" ]; then
    # Each JIT function's share of all the process's samples, told apart by
    # its instructions (learn4: one lock and 12 vdivps at the default
    # parameters; classify4: 4 vdivps; the annealing kernel the largest).
    python3 - "$OUT/jit_ips.txt" "$bench" <<'EOF'
import collections, re, subprocess, sys
ips = [int(x, 16) for x in open(sys.argv[1])]
pages = collections.Counter(ip >> 12 for ip in ips)
runs, cur = [], []
for p in sorted(pages):
    if cur and p > cur[-1] + 2:
        runs.append(cur)
        cur = []
    cur.append(p)
runs.append(cur)
line = re.compile(r"\s*(?:=>\s*)?(0x[0-9a-f]+)(?:\s*<[^>]*>)?:\s*(\S+)\s*(.*)")
for r in runs:
    lo, hi = r[0] << 12, (r[-1] + 1) << 12
    if sum(pages[p] for p in r) < 0.003 * len(ips) or lo >> 47:
        continue  # too few samples, or the kernel's
    dis = subprocess.run(["gdb", "-p", sys.argv[2], "-batch", "-ex", f"x/{(hi - lo) // 3}i {lo:#x}"],
                         capture_output=True, text=True).stdout
    ins = [(int(m[1], 16), m[2], m[3]) for m in map(line.match, dis.splitlines()) if m]
    starts = [i for i, (_, op, a) in enumerate(ins) if op == "push" and a == "%rbp"] + [len(ins)]
    for s, e in zip(starts, starts[1:]):
        n = sum(1 for ip in ips if ins[s][0] <= ip <= ins[e - 1][0])
        if n >= 0.003 * len(ips):
            ops = [op for _, op, _ in ins[s:e]]
            print(f"{ins[s][0]:#x}: {e - s} instructions, lock {ops.count('lock')}, "
                  f"vdivps {ops.count('vdivps')}: {100 * n / len(ips):.1f} % of the samples")
EOF
    exit 0
fi
read -r LO HI < <(python3 - "$OUT/jit_ips.txt" "${RANK:-0}" <<'EOF'
import collections, sys
ips = [int(x, 16) for x in open(sys.argv[1])]
pages = collections.Counter(ip >> 16 for ip in ips)
# The largest run of consecutive 64 KB pages with samples, by samples.
runs, cur = [], []
for p in sorted(pages):
    if cur and p != cur[-1] + 1:
        runs.append(cur)
        cur = []
    cur.append(p)
runs.append(cur)
runs.sort(key=lambda r: -sum(pages[p] for p in r))
best = set(runs[min(int(sys.argv[2]), len(runs) - 1)])
inside = [ip for ip in ips if (ip >> 16) in best]
share = [sum(pages[p] for p in r) / max(len(ips), 1) for r in runs[:3]]
print("ranges by samples: " + ", ".join(f"{100 * x:.1f} %" for x in share)
      + f"; RANK={sys.argv[2]} taken", file=sys.stderr)
print(hex(min(inside)), hex(max(inside)))
EOF
)
N=$(( (HI - LO) / 3 + 16 ))
gdb -p "$bench" -batch -ex "x/${N}i $LO" 2>/dev/null | grep "^ *0x" >"$OUT/jit_dis.txt" || true
python3 - "$OUT/jit_ips.txt" "$OUT/jit_dis.txt" <<'EOF'
import bisect, collections, re, sys
ips = [int(x, 16) for x in open(sys.argv[1])]
ins = []
for line in open(sys.argv[2]):
    m = re.match(r"\s*(0x[0-9a-f]+)(?:\s*<[^>]*>)?:\s*(\S+)\s*(.*)", line)
    if m:
        ins.append((int(m[1], 16), m[2], m[3]))
addrs = [a for a, _, _ in ins]
kinds, total = collections.Counter(), 0
for ip in ips:
    if not addrs or not addrs[0] <= ip <= addrs[-1]:
        continue
    _, op, args = ins[bisect.bisect_right(addrs, ip) - 1]
    if "mov" in op and "(%" in args:
        src = args.split(",")[0]
        wide = re.search(r"%r[a-z0-9]+,", args) and not re.search(r"%r\d+d,", args)
        kind = f"{op} load" if "(%" in src else (f"{op} store" + (" (64-bit)" if wide else ""))
    else:
        kind = op
    kinds[kind] += 1
    total += 1
print(f"{total} samples in the kernel's code ({len(ins)} instructions read back)")
# llvmpipe's texel gathers: per-lane index extraction, loads inserted
# into vectors, and the transposes of four-component texels.
gather = sum(n for k, n in kinds.items() if k.split()[0] in ("vinserti128", "vinserti32x4", "vpextrd", "movslq", "vpunpckldq", "vpunpckhdq", "vpunpcklqdq", "vpunpckhqdq", "vpinsrd", "vmovd"))
print(f"{100 * gather / total:5.1f} %  gathers (index extraction, inserts, transposes)")
store64 = sum(n for k, n in kinds.items() if k.endswith("store (64-bit)"))
print(f"{100 * store64 / total:5.1f} %  64-bit scalar stores (the store loops' stores)")
# Loops: backward jumps. Short ones (60 instructions at most) are the
# per-lane loops of stores and atomics.
loops, short = [], set()
for i, (a, op, args) in enumerate(ins):
    m = re.search(r"0x[0-9a-f]+", args)
    if op.startswith("j") and m and int(m[0], 16) < a:
        k = bisect.bisect_left(addrs, int(m[0], 16))
        loops.append((k, i))
        if i - k <= 60:
            short.update(range(k, i + 1))
at = collections.Counter()
for ip in ips:
    if addrs and addrs[0] <= ip <= addrs[-1]:
        at[bisect.bisect_right(addrs, ip) - 1] += 1
print(f"{100 * sum(at[i] for i in short) / total:5.1f} %  short loops (per-lane stores and atomics)")
# The hottest loop of 61 to 3,000 instructions (classification's slot
# loop; the annealing kernel's row loop is longer).
mid = [(sum(at[j] for j in range(k, i + 1)), i - k + 1, k) for k, i in loops if 60 < i - k < 3000]
if mid and max(mid)[0] > total / 20:
    n, size, k = max(mid)
    print(f"{100 * n / total:5.1f} %  the hottest loop: {size} instructions at {ins[k][0]:#x}")
for kind, n in kinds.most_common(15):
    print(f"{100 * n / total:5.1f} %  {kind}")
EOF

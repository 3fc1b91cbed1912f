#!/usr/bin/env bash
# How long lavapipe's worker threads sit idle, and how unevenly its two
# threads finish a long dispatch (docs/performance.md, "Where the rest of
# a small frame goes"): runs `riskseg bench` on highway frames and records
# one second of scheduler switches with `perf record -e sched:sched_switch`
# (needs perf and permission to trace, e.g. root).
#
#   scripts/sched_idle.sh [BIN=target/release/riskseg] [SIZE=320x240]
#   FRAMES=300 DELAY=16 scripts/sched_idle.sh target/release/riskseg 1920x1080
#   WINDOWS=5 scripts/sched_idle.sh   # unpinned and pinned workers, alternately
#   MODES="pinned swapped" WIN=0.8 WINDOWS=3 scripts/sched_idle.sh  # the pinning reversed in turn
#
# Prints the idle fraction of the two CPUs (together, then per CPU with
# its idle gaps over 2 ms and the longest) and, over the pairs of worker
# runs longer than 0.6 ms that start together (classification at 320x240),
# the median difference of their end times; then, over every dispatch (a
# run of each worker starting together), the median start and end skews
# and the gap from one dispatch's last worker to the next dispatch, and
# the busy time of the two workers together (ms a second) and of the next
# two threads (lavapipe's queue thread, the caller's). FRAMES (default
# 1700) and DELAY (seconds before recording, default 9) as in the usage
# above; DATASET (highway) and OUT (target/perf, where sched.data goes) as
# for scripts/perf.sh. With WINDOWS=N it prints, for N pairs of windows in
# one process, the idle fraction and the dispatches a second with the
# compute workers unpinned and then pinned (docs/performance.md, "Workers
# one to a CPU"), and each worker's busy time; MODES (default "unpinned
# pinned") names the windows' modes in order, "swapped" pinning the
# workers to the CPUs in reverse order.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${1:-target/release/riskseg}
SIZE=${2:-320x240}
DATASET=${DATASET:-../shared/data/cdnet-highway}
OUT=${OUT:-target/perf}
mkdir -p "$OUT"
# The analysis of one trace (perf script's cpu,time,event,trace lines).
ANALYZE=$(cat <<'PY'
import bisect, collections, re, statistics, sys
pat = re.compile(r"\[(\d+)\]\s+([\d.]+): sched:sched_switch: .*prev_pid=(\d+) .*next_pid=(\d+)")
runs, cur, t0, t1 = collections.defaultdict(list), {}, None, None
where = collections.defaultdict(list)
idle_gaps = collections.defaultdict(list)
for line in sys.stdin:
    m = pat.match(line)
    if not m:
        continue
    cpu, t, prev, nxt = int(m[1]), float(m[2]), int(m[3]), int(m[4])
    t0 = t if t0 is None else t0
    t1 = t
    if cpu in cur:
        start, tid = cur[cpu]
        runs[tid].append((start, t))
        where[tid].append((cpu, t - start))
        if tid == 0:
            idle_gaps[cpu].append(t - start)
    cur[cpu] = (t, nxt)
busy = collections.Counter({tid: sum(b - a for a, b in iv) for tid, iv in runs.items()})
workers = [tid for tid, _ in busy.most_common(3) if tid != 0][:2]
long_runs = [[iv for iv in runs[w] if iv[1] - iv[0] > 0.0006] for w in workers]
skews = [abs(a[1] - b[1]) for a in long_runs[0] for b in long_runs[1] if abs(a[0] - b[0]) < 0.0003]
cpus = len({c for c in cur})
print(f"idle fraction {busy[0] / (cpus * (t1 - t0)):.3f} over {t1 - t0:.2f} s")
for c, gaps in sorted(idle_gaps.items()):
    print(f"cpu {c}: idle {sum(gaps) / (t1 - t0):.3f}, {len(gaps)} idle gaps, {sum(g > 0.002 for g in gaps)} over 2 ms, longest {max(gaps) * 1e3:.1f} ms")
if skews:
    print(f"{len(skews)} long dispatches, median end skew {statistics.median(skews) * 1e6:.0f} us")
# Every dispatch: a run of each worker starting within 150 us of that
# of the other. Between two of them the CPUs wait for the chain of wake-ups
# (last worker done -> queue thread -> next dispatch queued -> workers).
other = sorted(runs[workers[1]])
starts = [b[0] for b in other]
pairs = sorted((min(a[0], b[0]), max(a[0], b[0]), min(a[1], b[1]), max(a[1], b[1]))
               for a in runs[workers[0]]
               for b in other[bisect.bisect_left(starts, a[0] - 0.00015):bisect.bisect_right(starts, a[0] + 0.00015)])
gaps = [n[0] - p[3] for p, n in zip(pairs, pairs[1:]) if 0 < n[0] - p[3] < 0.0005]
if len(pairs) > 1 and gaps:
    span = t1 - t0
    start_skew = [p[1] - p[0] for p in pairs]
    end_skew = [p[3] - p[2] for p in pairs]
    print(f"{len(pairs) / span:.0f} dispatches/s: median start skew {statistics.median(start_skew) * 1e6:.0f} us, "
          f"end skew {statistics.median(end_skew) * 1e6:.0f} us, gap between dispatches {statistics.median(gaps) * 1e6:.0f} us "
          f"(both workers off the CPUs {sum(gaps) / span:.3f} of the time)")
print(f"workers busy {sum(busy[w] for w in workers) / (t1 - t0) * 1e3:.0f} ms/s together")
# Each worker's own busy time, by its thread id and the CPU it ran on most.
cpu_of = {w: collections.Counter(c for c, _ in where[w]).most_common(1)[0][0] for w in workers if where[w]}
print("worker busy " + ", ".join(f"{w}@cpu{cpu_of.get(w, '?')} {busy[w] / (t1 - t0) * 1e3:.0f} ms/s" for w in sorted(workers)))
others = [tid for tid, _ in busy.most_common(6) if tid != 0 and tid not in workers][:2]
print("next busiest threads (the queue thread, the calling thread): "
      + ", ".join(f"{busy[tid] / (t1 - t0) * 1e3:.0f} ms/s" for tid in others))
PY
)
analyze() {
    perf script -i "$1" -F cpu,time,event,trace 2>/dev/null | python3 -c "$ANALYZE"
}

if [ -z "${WINDOWS:-}" ]; then
    "$BIN" bench "$DATASET" --size "$SIZE" --frames "${FRAMES:-1700}" --warmup 1 --json >/dev/null 2>&1 &
    bench=$!
    sleep "${DELAY:-9}" # frames loaded, measured pass running
    perf record -a -e sched:sched_switch -o "$OUT/sched.data" sleep 1 >/dev/null 2>&1
    wait "$bench"
    analyze "$OUT/sched.data"
    exit 0
fi

# WINDOWS=N: one bench with its workers unpinned (--no-pin-workers), then N
# pairs of windows of WIN seconds (0.7), the workers left to the OS in the
# first and pinned one to a CPU with taskset in the second; the workers are
# found as src/vk/workers.rs finds them (the unnamed threads after the last
# llvmpipe-N).
"$BIN" bench "$DATASET" --size "$SIZE" --frames "${FRAMES:-20000}" --warmup 1 --json --no-pin-workers >/dev/null 2>&1 &
bench=$!
trap 'kill "$bench" 2>/dev/null || true' EXIT
sleep "${DELAY:-9}"
threads=$(for t in /proc/"$bench"/task/*; do echo "$(basename "$t") $(cat "$t/comm")"; done | sort -n)
main_name=$(cat /proc/"$bench"/comm)
last=$(echo "$threads" | awk '$2 ~ /^llvmpipe-[0-9]+$/ {n = NR} END {print n}')
count=$(echo "$threads" | awk '$2 ~ /^llvmpipe-[0-9]+$/' | wc -l)
workers=$(echo "$threads" | tail -n +"$((last + 1))" | awk -v n="$main_name" '$2 == n {print $1}' | head -n "$count")
all=$(taskset -pc "$bench" | sed 's/.*: //')
echo "workers: $(echo $workers) (CPUs $all)"
nw=$(echo $workers | wc -w)
for _ in $(seq "$WINDOWS"); do
    for mode in ${MODES:-unpinned pinned}; do
        i=0
        for t in $workers; do
            case $mode in
                pinned) taskset -pc "$i" "$t" >/dev/null ;;
                swapped) taskset -pc "$((nw - 1 - i))" "$t" >/dev/null ;;
                *) taskset -pc "$all" "$t" >/dev/null ;;
            esac
            i=$((i + 1))
        done
        sleep 0.2
        perf record -a -e sched:sched_switch -o "$OUT/sched.data" sleep "${WIN:-0.7}" >/dev/null 2>&1
        echo "$mode: $(analyze "$OUT/sched.data" | grep -E "^idle fraction|dispatches/s|^worker busy" | sed 's/: median.*//' | paste -sd ';' -)"
    done
done

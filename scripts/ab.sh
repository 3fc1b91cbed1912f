#!/usr/bin/env bash
# A/B timing of two riskseg binaries on this machine, alternating A B A B …
# so that both see the same drift of a shared VM (docs/performance.md,
# "What each optimization moved"). Prints every run, then the medians of
# fps and of the GPU ms of edges, classify, anneal, learn and the total;
# compare a stage by its ratio to a stage neither binary changed.
#
#   scripts/ab.sh BIN_A BIN_B [ROUNDS=4] [SIZE=1920x1080] [FRAMES=8]
#
# Synthetic frames of `riskseg bench`, or the frames of $INPUT (a frame
# folder or CDnet dataset) after $WARMUP unmeasured ones (default 3); build
# B with CARGO_TARGET_DIR set elsewhere, or copy target/release/riskseg
# aside between builds. $ARGS_A and $ARGS_B are extra `bench` options for
# each side, so that one binary can be compared with itself:
#   ARGS_A=--no-pin-workers scripts/ab.sh BIN BIN 10 320x240 300
# $PRE_A and $PRE_B are shell commands run before each run of that side
# (a setting of the machine switched per side), $POST one run at the end:
#   H=/sys/module/haltpoll/parameters/guest_halt_poll_ns
#   PRE_A="echo 0 >$H" PRE_B="echo 200000 >$H" POST="echo 0 >$H" \
#       scripts/ab.sh BIN BIN 8 320x240 300
# The summary also counts the pairs in which B had the higher fps.
set -euo pipefail
A=$1
B=$2
ROUNDS=${3:-4}
SIZE=${4:-1920x1080}
FRAMES=${5:-8}
WARMUP=${WARMUP:-3}
for _ in $(seq "$ROUNDS"); do
    for v in A B; do
        bin=$A
        extra=${ARGS_A:-}
        pre=${PRE_A:-}
        if [ "$v" = B ]; then
            bin=$B
            extra=${ARGS_B:-}
            pre=${PRE_B:-}
        fi
        if [ -n "$pre" ]; then
            eval "$pre"
        fi
        # shellcheck disable=SC2086 # the extra options split on spaces
        "$bin" bench ${INPUT:+"$INPUT"} --size "$SIZE" --frames "$FRAMES" --warmup "$WARMUP" $extra --json 2>/dev/null |
            python3 -c "import json, sys
d = json.load(sys.stdin)[0]
print('$v', round(d['fps'], 2), ' '.join(f'{k}={d[\"gpu_ms\"][k]:.2f}' for k in ('edges', 'classify', 'anneal', 'learn', 'total')))"
    done
done | tee /dev/stderr | python3 -c "import statistics as st, sys
rows = {}
for line in sys.stdin:
    v, fps, *kv = line.split()
    rows.setdefault(v, []).append((float(fps), dict((k, float(x)) for k, x in (p.split('=') for p in kv))))
for v, rs in sorted(rows.items()):
    med = {k: st.median(r[1][k] for r in rs) for k in rs[0][1]}
    print(v, 'median fps', round(st.median(r[0] for r in rs), 2), ' '.join(f'{k}={m:.2f}' for k, m in med.items()))
pairs = list(zip(rows.get('A', []), rows.get('B', [])))
print('B higher fps in', sum(b[0] > a[0] for a, b in pairs), 'of', len(pairs), 'pairs')"
if [ -n "${POST:-}" ]; then
    eval "$POST"
fi

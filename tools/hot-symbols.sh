#!/usr/bin/env bash
# Writes agent/hot-symbols.txt again: the agent binary's functions that run in the steady state,
# hottest first, from `perf` samples of every agent in a bench run of 100 buoys (agent/build.rs
# lays them out first). Run it from a release build, on an otherwise idle machine, as root or with
# kernel.perf_event_paranoid at most 0. About a minute.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release
[[ -x $bin/orchestrator && -x $bin/agent ]] || { echo "build first: cargo build --release --workspace" >&2; exit 1; }
command -v perf >/dev/null || { echo "perf is not installed" >&2; exit 1; }
tmp=$(mktemp -d)
"$bin/orchestrator" bench run --buoys 100 --duration 3000 --repeats 1 >"$tmp/bench.log" 2>&1 &
bench=$!
cleanup() { kill "$bench" 2>/dev/null || true; wait "$bench" 2>/dev/null || true; rm -rf "$tmp"; }
trap cleanup EXIT
# The steady state: once the run has reported its first tenth (its ticks, not its start-up).
until grep -q "^simulated" "$tmp/bench.log"; do
  kill -0 "$bench" 2>/dev/null || { cat "$tmp/bench.log" >&2; exit 1; }
  sleep 1
done
perf record -a -F 9999 -o "$tmp/perf.data" -- sleep 20 >/dev/null 2>&1
perf script -i "$tmp/perf.data" --no-demangle -F comm,ip,sym,dso 2>/dev/null \
  | awk -v dso="($(realpath "$bin/agent"))" '$NF == dso { print $3 }' \
  | sort | uniq -c | sort -k1,1nr -k2 | awk '{ print $2 }' >"$tmp/hot.txt"
[[ -s $tmp/hot.txt ]] || { echo "no samples of the agent binary" >&2; exit 1; }
mv "$tmp/hot.txt" agent/hot-symbols.txt
echo "agent/hot-symbols.txt: $(wc -l <agent/hot-symbols.txt) functions"

#!/usr/bin/env bash
# The truth digest of every shipped scenario that runs a swarm, one line each: run it before and
# after a change that must not change behaviour, and compare (`diff`). Long scenarios are cut
# with --until (the digest covers the ticks run). two-hosts.toml runs with a host daemon on this
# machine. Uses the release binaries already built (`cargo build --release --workspace`), or
# those in BIN_DIR.
#
#   scripts/digests.sh > before.txt; ...; scripts/digests.sh > after.txt; diff before.txt after.txt
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${BIN_DIR:-target/release}/orchestrator
out=$(mktemp -d "${TMPDIR:-/tmp}/digests.XXXXXX")
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$out"' EXIT

# scenario, then the extra arguments of its run.
cases=(
  "quickstart.toml|"
  "paper-field-22.toml|"
  "rehearsal-site.toml|--until 300"
  "speed-trial-100m.toml|"
  "soak-loss-ramp.toml|"
  "soak-latency-ramp.toml|"
  "soak-partition.toml|"
  "soak-long.toml|--until 600"
  "soak-day-100.toml|--until 120"
  "waves-still.toml|--until 300"
)
for c in "${cases[@]}"; do
  file=${c%%|*}
  args=${c#*|}
  name=${file%.toml}
  # A run whose expectations fail still has a digest: it is the truth that must not change.
  # shellcheck disable=SC2086
  "$bin" run "scenarios/$file" --out "$out/$name" $args >"$out/$name.stdout" 2>"$out/$name.stderr" || true
  digest=$(sed -n 's/^truth digest //p' "$out/$name.stdout")
  echo "$file ${args:-(whole)} ${digest:-FAILED: $(tail -n 1 "$out/$name.stderr")}"
done

# Over two hosts: the orchestrator prints the key the host logs in with while it waits.
"$bin" run scenarios/two-hosts.toml --out "$out/two-hosts" --until 60 >"$out/two-hosts.stdout" 2>"$out/two-hosts.stderr" &
run_pid=$!
key=""
for _ in $(seq 1 100); do
  key=$(sed -n 's/.*--key \([0-9a-f]*\).*/\1/p' "$out/two-hosts.stderr" | head -n 1)
  [ -n "$key" ] && break
  sleep 0.1
done
"$bin" host --join tcp/127.0.0.1:7447 --name b --key "$key" --once --out "$out/host-b" >"$out/host-b.log" 2>&1 &
wait "$run_pid" || true
wait || true
digest=$(sed -n 's/^truth digest //p' "$out/two-hosts.stdout")
echo "two-hosts.toml --until 60 ${digest:-FAILED: $(tail -n 1 "$out/two-hosts.stderr")}"

#!/usr/bin/env python3
"""Where the cores sit idle during an emulated run, and what the other core runs meanwhile.

Record the scheduler's switches on every core for a few seconds of a run, then read them:

    target/release/orchestrator bench run --buoys 100 --duration 900 --repeats 1 &
    sleep 40; perf record -e sched:sched_switch -a -o /tmp/sched.data -- sleep 3 >/dev/null 2>&1
    kill -INT %1
    python3 tools/sched-idle.py /tmp/sched.data

Each thread is named by its role from the process it belongs to (the world, the radio emulator's
main or zenoh thread, an agent's main or zenoh thread, the orchestrator's threads by name).
Prints each role's share of the cores' time, the idle time by what the other core ran, the idle
intervals' lengths, and what the other core ran during the idle intervals over 0.5 ms. Written
for the project's 2-core machine: cores 0 and 1.
"""
import collections
import re
import subprocess
import sys


def perf_script(data, *args):
    return subprocess.run(["perf", "script", "-i", data, *args], capture_output=True, text=True, check=True).stdout


def main(data):
    threads = {}  # tid -> (pid, comm)
    for line in perf_script(data, "--show-task-events").splitlines():
        m = re.search(r"PERF_RECORD_COMM: (.*):(\d+)/(\d+)", line)
        if m:
            threads[int(m.group(3))] = (int(m.group(2)), m.group(1))
    process = {pid: comm for tid, (pid, comm) in threads.items() if tid == pid}

    def role(tid):
        if tid == 0:
            return "idle"
        if tid not in threads:
            return "other"
        pid, comm = threads[tid]
        kind = process.get(pid, "?")
        if kind == "world":
            return "world"
        if kind == "radio-emu":
            return "emulator-main" if tid == pid else "emulator-zenoh"
        if kind == "orchestrator":
            return "orchestrator-" + comm
        if kind == "agent":
            return "agent-main" if tid == pid else "agent-zenoh"
        return "other"

    switches = []
    for line in perf_script(data, "-F", "cpu,time,trace").splitlines():
        m = re.match(r"\[(\d+)\]\s+([\d.]+): .*next_pid=(\d+)", line)
        if m:
            switches.append((float(m.group(2)), int(m.group(1)), int(m.group(3))))
    switches.sort()
    if not switches:
        sys.exit(f"{data}: no sched_switch events")

    running = {0: None, 1: None}
    last = switches[0][0]
    by_role = collections.Counter()
    idle_beside = collections.Counter()
    idle_since = {}
    beside_this_gap = {0: collections.Counter(), 1: collections.Counter()}
    beside_long_gaps = collections.Counter()
    gaps = []
    for t, cpu, tid in switches:
        dt = t - last
        if None not in running.values():
            roles = (role(running[0]), role(running[1]))
            for r in roles:
                by_role[r] += dt
            if "idle" in roles:
                idle_beside[roles[1] if roles[0] == "idle" else roles[0]] += dt
            for c in (0, 1):
                if running[c] == 0:
                    beside_this_gap[c][roles[1 - c]] += dt
        last = t
        if running[cpu] == 0 and cpu in idle_since:
            gap = t - idle_since[cpu]
            gaps.append(gap)
            if gap > 5e-4:
                beside_long_gaps.update(beside_this_gap[cpu])
        if tid == 0:
            idle_since[cpu] = t
            beside_this_gap[cpu] = collections.Counter()
        running[cpu] = tid

    span = sum(by_role.values()) / 2
    print(f"{span:.2f} s of two cores")
    for r, v in by_role.most_common():
        print(f"  {r:26s} {100 * v / (2 * span):5.1f} % of the cores' time")
    print("a core idle while the other runs:")
    for r, v in idle_beside.most_common(10):
        print(f"  {r:26s} {100 * v / span:5.1f} % of the time")
    gaps.sort()
    n = len(gaps)
    print(f"idle intervals: {n}, {n / span:.0f} a second; median {1e6 * gaps[n // 2]:.0f} us, 90th percentile "
          f"{1e6 * gaps[int(0.9 * n)]:.0f} us; {sum(g for g in gaps if g > 1e-3):.3f} s of {sum(gaps):.3f} in those over 1 ms")
    total = sum(beside_long_gaps.values())
    print("during the idle intervals over 0.5 ms, the other core ran:")
    for r, v in beside_long_gaps.most_common(8):
        print(f"  {r:26s} {100 * v / total:5.1f} %")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "perf.data")

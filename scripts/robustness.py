#!/usr/bin/env python3
"""The repeated cases of issue 29, counted: what the suite runs once each, run many times.

    scripts/robustness.py [--only CASE] [--tries N]     # after cargo build --release --workspace

Cases (default tries in brackets):
  full-disk [20]   quickstart into a 380 KiB tmpfs: exit 1, summary.json says the recorder failed
                   naming run.mcap, nothing of the run left in /dev/shm or the process table
  term-cont [50]   SIGTERM then SIGCONT to each kind of process (world, radio-emu, agent,
                   orchestrator, the field build's agent, a host daemon): it is gone within 10 s
  pause [20]       each process (agent, world, orchestrator: grace 10 s, paused 9 s; radio-emu:
                   grace 20 s, paused 18 s) paused for 90% of the grace period: the same digest
  ctl-held [5]     `orchestrator ctl RUN hold` with 50 idle connections held open: ok, and the
                   hold it reports is the one carried out

Needs root for the tmpfs. Prints a line per try and a count per case; exits 1 if any failed.
"""

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release"
ORCH = str(BIN / "orchestrator")


def scenario_with_grace(work, grace_s):
    text = (ROOT / "scenarios" / "quickstart.toml").read_text()
    text = text.replace("duration_s = 90.0", f"duration_s = 90.0\ngrace_s = {grace_s}")
    path = Path(work) / f"quickstart-grace{grace_s}.toml"
    path.write_text(text)
    return path


def start(scen, out, *args):
    out = Path(out)
    err = open(str(out) + ".stderr", "w")
    return subprocess.Popen([ORCH, "run", str(scen), "--out", str(out), *args], stdout=subprocess.DEVNULL, stderr=err)


def wait_for(path, needle, timeout=120):
    end = time.time() + timeout
    while time.time() < end:
        try:
            if needle in Path(path).read_text():
                return True
        except OSError:
            pass
        time.sleep(0.05)
    return False


def children(pid):
    """(pid, name) of every descendant of pid."""
    out = []
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            kids = []
        for k in kids:
            k = int(k)
            try:
                name = Path(f"/proc/{k}/comm").read_text().strip()
            except OSError:
                continue
            out.append((k, name))
            todo.append(k)
    return out


def alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return False


def run_files(pid):
    return [n for n in os.listdir("/dev/shm") if n.startswith(f"iox2_bst-{pid}-") or n.startswith(f"bst-{pid}-")]


def summary(out):
    return json.loads((Path(out) / "summary.json").read_text())


def case_full_disk(work, k):
    disk = Path(work) / f"disk{k}"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=380k", "tmpfs", str(disk)], check=True)
    try:
        out = disk / "out"
        p = subprocess.Popen([ORCH, "run", str(ROOT / "scenarios" / "quickstart.toml"), "--out", str(out), "--realtime", "10"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _, stderr = p.communicate(timeout=240)
        s = summary(out)
        mcap = str(out / "run.mcap")
        ok = (
            p.returncode == 1
            and s["outcome"].startswith(f"recorder failed: cannot write {mcap} at tick")
            and "No space left on device" in stderr
            and not run_files(p.pid)
            and not children(p.pid)
        )
        return ok, f"exit {p.returncode}, {s['outcome'][:80]}, shm left {len(run_files(p.pid))}"
    finally:
        subprocess.run(["umount", "-l", str(disk)])


def case_term_cont(work, k, kind):
    scen = ROOT / "scenarios" / "quickstart.toml"
    out = Path(work) / f"tc-{kind}-{k}"
    host = None
    if kind == "field-agent":
        p = start(ROOT / "scenarios" / "quickstart.toml", out, "--realtime", "1", "--until", "300", "--hardware", "serial")
    elif kind == "host":
        text = scen.read_text() + '\n[hosts]\nremote = ["b"]\nlisten = "tcp/127.0.0.1:7447"\njoin_timeout_s = 60.0\nkey_file = "hosts.key"\n'
        (Path(work) / "hosts.key").write_text("robustness-key-0123456789\n")
        hs = Path(work) / "two-hosts.toml"
        hs.write_text(text)
        p = start(hs, out, "--realtime", "2", "--until", "300")
        host = subprocess.Popen([ORCH, "host", "--join", "tcp/127.0.0.1:7447", "--name", "b", "--once", "--key-file", str(Path(work) / "hosts.key"), "--out", str(Path(work) / f"host-{k}")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    else:
        p = start(scen, out, "--realtime", "2", "--until", "300")
    try:
        if not wait_for(out / "logs" / "world.log", "all nodes ready"):
            return False, "never started"
        time.sleep(1.0)
        if kind == "orchestrator":
            victim = p.pid
        elif kind == "host":
            victim = host.pid
        else:
            name = "agent" if kind in ("agent", "field-agent") else kind
            victim = next(pid for pid, n in children(p.pid) if n == name)
        os.kill(victim, signal.SIGTERM)
        os.kill(victim, signal.SIGCONT)
        end = time.time() + 10
        while alive(victim) and time.time() < end:
            time.sleep(0.02)
        gone = not alive(victim)
        return gone, ("gone" if gone else "STILL RUNNING after 10 s")
    finally:
        for proc in (p, host):
            if proc is not None:
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


BASELINES = {}


def case_pause(work, k, kind):
    grace = 20.0 if kind == "radio-emu" else 10.0
    scen = scenario_with_grace(work, grace)
    args = ["--until", "20", "--realtime", "5"]
    if grace not in BASELINES:
        out = Path(work) / f"baseline-{grace}"
        start(scen, out, *args).wait()
        BASELINES[grace] = summary(out)["truth_digest"]
    out = Path(work) / f"pause-{kind}-{k}"
    p = start(scen, out, *args)
    if not wait_for(out / "logs" / "world.log", "all nodes ready"):
        p.kill()
        return False, "never started"
    time.sleep(2.0)
    victim = p.pid if kind == "orchestrator" else next(pid for pid, n in children(p.pid) if n == kind)
    os.kill(victim, signal.SIGSTOP)
    time.sleep(0.9 * grace)
    os.kill(victim, signal.SIGCONT)
    p.wait(timeout=240)
    s = summary(out)
    ok = p.returncode == 0 and s["outcome"] == "completed" and s["truth_digest"] == BASELINES[grace]
    return ok, f"{s['outcome'][:60]}, digest {'same' if s['truth_digest'] == BASELINES[grace] else 'DIFFERENT'}"


def case_ctl_held(work, k):
    out = Path(work) / f"ctl-{k}"
    p = start(ROOT / "scenarios" / "quickstart.toml", out, "--realtime", "2", "--until", "40")
    try:
        if not wait_for(out / "logs" / "world.log", "all nodes ready"):
            return False, "never started"
        time.sleep(1.0)
        held = []
        for _ in range(50):
            s = socket.socket(socket.AF_UNIX)
            s.connect(str(out / "ctl.sock"))
            held.append(s)
        t = time.time()
        done = subprocess.run([ORCH, "ctl", str(out), "hold"], capture_output=True, text=True)
        took = time.time() - t
        for s in held:
            s.close()
        p.wait(timeout=240)
        said = done.stdout.strip()
        m = re.match(r"ok: hold at t = ([0-9.]+) s", said)
        operator = (out / "operator.toml").read_text()
        ok = done.returncode == 0 and m is not None and f"at_s = {m.group(1)}" in operator and operator.count('command = "hold"') == 1
        return ok, f"answered in {took:.2f} s: {said or done.stderr.strip()}"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only")
    ap.add_argument("--tries", type=int)
    a = ap.parse_args()
    cases = [
        ("full-disk", 20, [None]),
        ("term-cont", 50, ["world", "radio-emu", "agent", "orchestrator", "field-agent", "host"]),
        ("pause", 20, ["agent", "world", "orchestrator", "radio-emu"]),
        ("ctl-held", 5, [None]),
    ]
    failed = 0
    with tempfile.TemporaryDirectory(prefix="bst-robustness-") as work:
        for name, tries, kinds in cases:
            if a.only and a.only != name:
                continue
            for kind in kinds:
                n = a.tries or tries
                good = 0
                for k in range(n):
                    fn = globals()["case_" + name.replace("-", "_")]
                    ok, said = fn(work, k) if kind is None else fn(work, k, kind)
                    good += ok
                    print(f"{name} {kind or ''} {k + 1}/{n}: {'ok' if ok else 'FAILED'}: {said}", flush=True)
                print(f"== {name} {kind or ''}: {good} of {n}", flush=True)
                failed += n - good
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()

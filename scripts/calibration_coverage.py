#!/usr/bin/env python3
"""How often `orchestrator calibrate`'s 95% intervals hold the truth: scenarios/calibration-known.toml
run under SEEDS different seeds (the world's draws change, its parameters do not), each recording
calibrated, and per fitted field the share of intervals that hold the value the world was given.

    cargo build --release --workspace && python3 scripts/calibration_coverage.py [SEEDS] [DIR]
"""
import json, pathlib, re, subprocess, sys, tomllib

seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 20
root = pathlib.Path(__file__).resolve().parent.parent
work = pathlib.Path(sys.argv[2] if len(sys.argv) > 2 else "/tmp/calibration-coverage")
work.mkdir(parents=True, exist_ok=True)
orchestrator = root / "target/release/orchestrator"
text = (root / "scenarios/calibration-known.toml").read_text()
s = tomllib.loads(text)
truth = {
    "world.gps.noise_m": s["world"]["gps"]["noise_m"],
    "world.gps.bias_m": s["world"]["gps"]["bias_m"],
    "world.gps.bias_time_s": s["world"]["gps"]["bias_time_s"],
    "world.current.drift_mps.0": s["world"]["current"]["drift_mps"][0],
    "world.current.drift_mps.1": s["world"]["current"]["drift_mps"][1],
    "world.compass.noise_deg": s["world"]["compass"]["noise_deg"],
    "radio.physical.far_exponent": s["radio"]["physical"]["far_exponent"],
    "radio.physical.shadowing_db": s["radio"]["physical"]["shadowing_db"],
}
for i, f in enumerate(s["fleet"]):
    for key in ("battery_wh", "drag_quadratic_n_s2_per_m2", "added_mass_kg"):
        if key in f:
            truth[f"fleet.{i}.{key}"] = f[key]
held = {k: 0 for k in truth}
determined = {k: 0 for k in truth}
values = {k: [] for k in truth}
for seed in range(1, seeds + 1):
    scenario = work / f"seed-{seed}.toml"
    scenario.write_text(re.sub(r"(?m)^seed = \d+", f"seed = {seed}", text))
    run = work / f"run-{seed}"
    subprocess.run([orchestrator, "run", scenario, "--out", run], check=True, capture_output=True)
    out = work / f"cal-{seed}"
    subprocess.run([orchestrator, "calibrate", run / "run.mcap", "--scenario", scenario, "--out", out], check=True, capture_output=True)
    fitted = {f["field"]: f for f in json.loads((out / "calibration.json").read_text())["fitted"]}
    for k, v in truth.items():
        i = fitted.get(k, {}).get("interval")
        if i is None:
            continue
        determined[k] += 1
        held[k] += i["lo"] <= v <= i["hi"]
        values[k].append(i["value"])
    print(f"seed {seed} done", file=sys.stderr)
print(f"{'field':<36} {'truth':>8} {'mean fit':>9} {'determined':>11} {'held':>6}")
for k, v in truth.items():
    mean = sum(values[k]) / len(values[k]) if values[k] else float("nan")
    held_of = f"{held[k]}/{determined[k]}"
    print(f"{k:<36} {v:>8.3f} {mean:>9.3f} {determined[k]:>5}/{seeds:<5} {held_of:>6}")

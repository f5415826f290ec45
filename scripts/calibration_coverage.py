#!/usr/bin/env python3
"""How often `orchestrator calibrate`'s 95% intervals hold the truth: scenarios/calibration-known.toml
run under SEEDS different seeds (the world's draws change, its parameters do not), each recording
calibrated, and per fitted field the share of intervals that hold the value the world was given.
With --short, a trial's short still stretch instead: the nine buoys still for 300 s (their
mission after the run), fixes at 2 Hz, a bias of 1.3 m and 40 s over 0.5 m of noise.

    cargo build --release --workspace && python3 scripts/calibration_coverage.py [--short] [SEEDS] [DIR]
"""
import json, pathlib, re, subprocess, sys, tomllib

short = "--short" in sys.argv
args = [a for a in sys.argv[1:] if a != "--short"]
seeds = int(args[0]) if len(args) > 0 else 20
root = pathlib.Path(__file__).resolve().parent.parent
work = pathlib.Path(args[1] if len(args) > 1 else "/tmp/calibration-coverage" + ("-short" if short else ""))
work.mkdir(parents=True, exist_ok=True)
orchestrator = root / "target/release/orchestrator"
text = (root / "scenarios/calibration-known.toml").read_text()
if short:
    for a, b in [("duration_s = 460.0", "duration_s = 300.0"), ("start_s = 400.0", "start_s = 1000.0"), ("rate_hz = 1.0", "rate_hz = 2.0"),
                 ("noise_m = 1.2", "noise_m = 0.5"), ("bias_m = 0.8", "bias_m = 1.3"), ("bias_time_s = 20.0", "bias_time_s = 40.0")]:
        assert a in text, a
        text = text.replace(a, b)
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

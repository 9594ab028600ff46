#!/usr/bin/env python3
"""A worked sun-tooth crack detector on a gearbox-sim data set.

Runs the sweep launch_configs/sweeps/detector_crack.yaml (crack severity 0 =
healthy and four severities, two torques, two accelerometer noise seeds), exports every case to Parquet, and computes per case
from the top housing accelerometer and the tacho:

- the fault-line feature: the Hann-windowed amplitude spectrum at the sun
  fault frequency f_s = N f_m / Z_s and at 2 f_s (root sum of squares), over
  a whole number of carrier turns (counted from the tacho pulses), after
  the first second;
- the kurtosis of the signal, for comparison: it barely moves (a crack of
  this model is a stiffness loss while one tooth meshes, not an impact).

The labels (severity) come from the exported fault ground truth
(ticks.parquet `fault.sun_crack.severity`, recorded on the faults topic).
Writes features.json (one entry per case) and a plot.

    target/test-venv/bin/python examples/detector_crack.py
    # options: --binary PATH --out DIR --plot PNG --jobs N

Needs numpy, pyarrow and matplotlib (scripts/test-requirements.txt).
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWEEP = os.path.join(ROOT, "launch_configs", "sweeps", "detector_crack.yaml")
SETTLE_S = 1.0
CHANNEL = "top_m_per_s2"


def default_binary():
    built = os.path.join(ROOT, "target", "release", "gearbox-sim")
    return built if os.path.exists(built) else (shutil.which("gearbox-sim") or built)


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stdout}{r.stderr}")
    return r


def sweep_and_export(binary, out, jobs):
    """The sweep (resumes if `out` holds it already) and one export per ok case."""
    cmd = [binary, "sweep", SWEEP, "--output", out]
    if jobs:
        cmd += ["--jobs", str(jobs)]
    run(cmd)
    manifest = pq.read_table(os.path.join(out, "manifest.parquet")).to_pydict()
    cases = []
    for i, status in enumerate(manifest["status"]):
        if status != "ok":
            sys.exit(f"case {manifest['case'][i]} failed: {manifest['error'][i]}")
        bag = os.path.join(out, manifest["bag"][i])
        tables = bag + ".tables"
        if not os.path.exists(os.path.join(tables, "accelerometers.parquet")):
            run([binary, "export", bag, "--parquet", tables])
        cases.append({
            "case": manifest["case"][i],
            "torque_n_m": manifest["operating.carrier_torque_n_m"][i],
            "noise_seed": manifest["sensors.noise_seed"][i],
            "tables": tables,
        })
    return cases


def hann_amplitude(x, rate_hz):
    """One-sided amplitude spectrum (a sine of amplitude A shows A), Hann window."""
    w = np.hanning(len(x))
    spec = np.abs(np.fft.rfft((x - x.mean()) * w)) * 2.0 / w.sum()
    return np.fft.rfftfreq(len(x), 1.0 / rate_hz), spec


def line(freqs, spec, f_hz):
    """The largest amplitude within one bin of f_hz."""
    k = int(round(f_hz / (freqs[1] - freqs[0])))
    return float(spec[k - 1:k + 2].max())


def features(case):
    t = case["tables"]
    acc = pq.read_table(os.path.join(t, "accelerometers.parquet"), columns=["time_s", CHANNEL])
    time_s = acc.column("time_s").to_numpy()
    x = acc.column(CHANNEL).to_numpy()
    meta = pq.read_schema(os.path.join(t, "accelerometers.parquet")).metadata
    rate = json.loads(meta[b"gearbox_sim.accelerometers"])["sample_rate_hz"]
    model = json.loads(meta[b"gearbox_sim.config_json"])["model"]
    geo = model["geometry"]
    planets = len(model["planet_angles_rad"])
    # Whole carrier turns between tacho pulses after the settling time.
    pulses = pq.read_table(os.path.join(t, "tacho_pulses.parquet")).to_pydict()
    turns = [p for p, s in zip(pulses["time_s"], pulses["shaft"]) if s == "carrier"]
    speed = pq.read_table(os.path.join(t, "tacho.parquet")).column("carrier_speed_rad_per_s").to_numpy()
    f_c = float(np.median(speed)) / (2 * math.pi)
    start = SETTLE_S
    whole = math.floor((time_s[-1] - start) * f_c + 1e-9)
    if turns:
        # Start on a pulse where one is early enough; else on the settling time.
        fit = [p for p in turns if p >= start and p + whole / f_c <= time_s[-1] + 1e-9]
        start = fit[0] if fit else start
    keep = (time_s > start) & (time_s <= start + whole / f_c + 1e-9)
    x = x[keep]
    f_m = geo["ring_teeth"] * f_c
    f_sun = planets * f_m / geo["sun_teeth"]
    freqs, spec = hann_amplitude(x, rate)
    a1, a2 = line(freqs, spec, f_sun), line(freqs, spec, 2 * f_sun)
    z = (x - x.mean()) / x.std()
    ticks = pq.read_table(os.path.join(t, "ticks.parquet"), columns=["time_s", "fault.sun_crack.severity"])
    severity = ticks.column("fault.sun_crack.severity").to_numpy()
    assert np.all(severity == severity[-1]), "a constant severity per case"
    return {
        "case": case["case"],
        "severity": float(severity[-1]),
        "torque_n_m": case["torque_n_m"],
        "noise_seed": case["noise_seed"],
        "fault_hz": f_sun,
        "carrier_turns": whole,
        "line_1x_m_per_s2": a1,
        "line_2x_m_per_s2": a2,
        "line_feature_m_per_s2": math.hypot(a1, a2),
        "kurtosis": float(np.mean(z ** 4)),
        "spectrum": (freqs, spec),
    }


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    severities = sorted({r["severity"] for r in rows})
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(severities)))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8), dpi=90)
    f_sun = rows[0]["fault_hz"]
    # Left: one spectrum per severity (180 kN m, seed 1) around the fault lines.
    for s, c in zip(severities, colours):
        r = next(r for r in rows if r["severity"] == s and r["torque_n_m"] == max(x["torque_n_m"] for x in rows)
                 and r["noise_seed"] == min(x["noise_seed"] for x in rows))
        freqs, spec = r["spectrum"]
        band = (freqs > 0.5) & (freqs < 2.6 * f_sun)
        ax1.semilogy(freqs[band], spec[band], color=c, lw=0.9, label=f"severity {s:g}")
    for k in (1, 2):
        ax1.axvline(k * f_sun, color="grey", ls=":", lw=0.8)
    ax1.set_xlabel("frequency (Hz)")
    ax1.set_ylabel("amplitude (m/s$^2$)")
    ax1.set_title(f"top accelerometer, lines at $N f_m / Z_s$ = {f_sun:g} Hz and 2x")
    ax1.legend(fontsize=7)
    # Right: the feature of every case against its labelled severity.
    for r in rows:
        jitter = (0.004 if r["torque_n_m"] > 1.5e5 else -0.004) + (0.002 if r["noise_seed"] > 1 else -0.002)
        ax2.semilogy(r["severity"] + jitter, r["line_feature_m_per_s2"], "o",
                     color="tab:green" if r["severity"] == 0 else "tab:red", ms=5)
    healthy = max(r["line_feature_m_per_s2"] for r in rows if r["severity"] == 0)
    ax2.axhline(healthy, color="tab:green", ls="--", lw=0.8, label="largest healthy")
    ax2.set_xlabel("crack severity (label from the faults topic)")
    ax2.set_ylabel("line amplitude at $f_s$ and $2 f_s$ (m/s$^2$)")
    ax2.set_title("20 runs: 2 torques x 2 seeds per severity")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--binary", default=default_binary())
    ap.add_argument("--out", default=os.path.join(ROOT, "target", "detector_crack"))
    ap.add_argument("--plot", default=os.path.join(ROOT, "docs", "figures", "detector_example.png"))
    ap.add_argument("--jobs", type=int, default=0, help="sweep worker threads (default: every core)")
    a = ap.parse_args()
    rows = [features(c) for c in sweep_and_export(a.binary, a.out, a.jobs)]
    rows.sort(key=lambda r: (r["severity"], r["torque_n_m"], r["noise_seed"]))
    print(f"{'case':>4} {'severity':>8} {'torque_kNm':>10} {'seed':>4} {'line_1x':>10} {'line_2x':>10} "
          f"{'feature':>10} {'kurtosis':>8}")
    for r in rows:
        print(f"{r['case']:>4} {r['severity']:>8g} {r['torque_n_m'] / 1e3:>10g} {r['noise_seed']:>4} "
              f"{r['line_1x_m_per_s2']:>10.3e} {r['line_2x_m_per_s2']:>10.3e} "
              f"{r['line_feature_m_per_s2']:>10.3e} {r['kurtosis']:>8.3f}")
    os.makedirs(os.path.dirname(os.path.abspath(a.plot)), exist_ok=True)
    plot(rows, a.plot)
    for r in rows:
        del r["spectrum"]
    with open(os.path.join(a.out, "features.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print(f"features: {os.path.join(a.out, 'features.json')}; plot: {a.plot}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The paper's parameter studies (Figures 10, 12, 13, 15, 16) from the
shipped sweep files in launch_configs/sweeps/paper/ (docs/PAPER_STUDIES.md).

For each figure: runs `gearbox-sim sweep FILE --output OUT/<fig>` (resumable:
a rerun skips finished cases), exports every case's bag with `gearbox-sim
export --parquet`, measures the figure's quantity on the analysed window
(after the sweep's settling time `duration_s`), writes a PNG to --figures
and the numbers to --figures/paper_studies_numbers.json and .md.

    target/test-venv/bin/python examples/paper_studies/paper_studies.py \
        [--bin target/release/gearbox-sim] [--out target/paper-studies] \
        [--jobs 2] [--only fig12,fig13] [--figures docs/figures]
"""

import argparse
import csv
import json
import math
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import yaml

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SWEEPS = ROOT / "launch_configs" / "sweeps" / "paper"
FILES = {
    "fig10": "fig10_carrier_ring_force.yaml",
    "fig12": "fig12_wedging_vs_clearance.yaml",
    "fig13": "fig13_max_gap.yaml",
    "fig13_grid": "fig13_gap_grid.yaml",
    "fig15_16": "fig15_16_forces_gap_090.yaml",
}
# Pressure angles of the example (Table 1), for the deflections.
ALPHA = {"sun": math.radians(28.0), "ring": math.radians(24.6)}
PLANETS = 3
OUT_OF_REACH_MM = 100.0  # a radial gap above this means "never closes"


def sweep_sha(sweep, plan):
    """The sweep's hash as `gearbox-sim sweep` computes it (file, then base config)."""
    h = hashlib.sha256(sweep.read_bytes())
    if plan.get("base_config"):
        h.update((sweep.parent / plan["base_config"]).read_bytes())
    return h.hexdigest()


def case_count(plan):
    return math.prod(len(v) for v in plan["grid"].values())


def cases(args, fig, measure):
    """Runs the sweep of `fig` with the real `gearbox-sim sweep`, shard by
    shard (`--shard i/n`: each shard's bags are measured, then deleted, so
    the disk holds one shard at a time); `measure(tk, plan, row)` gives each
    ok case's numbers, cached in OUT/<fig>/metrics.json (a rerun of the same
    sweep file measures nothing twice). Returns the plan and [(row, numbers)]."""
    sweep = Path(args.sweep.get(fig, SWEEPS / FILES[fig]))
    out = Path(args.out) / fig
    plan = yaml.safe_load(sweep.read_text())
    sha = sweep_sha(sweep, plan)
    cache_path = out / "metrics.json"
    cache = json.loads(cache_path.read_text()) if cache_path.is_file() else {}
    if cache.get("sweep_sha256") != sha:
        # Another sweep file (or none yet): its output goes, `sweep` refuses to mix sweeps.
        shutil.rmtree(out, ignore_errors=True)
        cache = {"sweep_sha256": sha, "cases": {}}
    out.mkdir(parents=True, exist_ok=True)
    n = case_count(plan)
    shards = max(1, math.ceil(n / args.shard_cases))
    for i in range(shards):
        if all(str(k) in cache["cases"] for k in range(i, n, shards)):
            continue
        cmd = [args.bin, "sweep", str(sweep), "--output", str(out), "--jobs", str(args.jobs)]
        if shards > 1:
            cmd += ["--shard", f"{i}/{shards}"]
        print("+", " ".join(cmd), flush=True)
        r = subprocess.run(cmd)
        if r.returncode not in (0, 1):  # 1: some case failed, listed in the manifest
            sys.exit(f"{fig}: `{' '.join(cmd)}` exited with {r.returncode}")
        stem = "manifest" if shards == 1 else f"manifest.shard-{i}-of-{shards}"
        with open(out / f"{stem}.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        failed = [x for x in rows if x["status"] != "ok"]
        if r.returncode != 0 or failed:
            sys.exit(f"{fig}: sweep failed ({len(failed)} failed cases): " + "; ".join(x["error"] for x in failed[:3]))
        for row in rows:
            if row["case"] in cache["cases"]:
                continue
            bag = out / row["bag"]
            tables = out / "tables" / bag.name
            subprocess.run(
                [args.bin, "export", str(bag), "--parquet", str(tables)],
                check=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            t = pq.read_table(tables / "ticks.parquet")
            tk = {c: t.column(c).to_numpy(zero_copy_only=False) for c in t.column_names}
            cache["cases"][row["case"]] = {"row": row, "numbers": measure(tk, plan, row)}
            shutil.rmtree(tables)
            if not args.keep_bags:
                shutil.rmtree(bag)
        cache_path.write_text(json.dumps(cache, default=float))
    got = [cache["cases"][str(k)] for k in range(n)]
    return plan, [(c["row"], c["numbers"]) for c in got]


def window(tk, plan):
    """Ticks after the settling time: the analysed carrier cycle(s)."""
    return tk["time_s"] > plan["duration_s"] + 1e-9


def fnum(row, name):
    return float(row[name])


def cpu_seconds(got):
    return sum(float(row["wall_time_s"]) for row, _ in got)


def mesh_names():
    return [f"planet_{j}.{g}" for j in range(1, PLANETS + 1) for g in ("sun", "ring")]


def deflections(tk, j, gear):
    """Drive, back and radial deflections (m) of planet j's mesh from the
    coordinates (MODEL.md, equal spacing); dR is checked against the
    exported radial closure."""
    psi = 2 * math.pi * (j - 1) / PLANETS
    a = ALPHA[gear]
    p = lambda n: tk[n + ".position_m"]  # noqa: E731
    zeta, eta, u = p(f"planet_{j}.zeta"), p(f"planet_{j}.eta"), p(f"planet_{j}.u")
    if gear == "sun":
        xs, ys, us = p("sun.x"), p("sun.y"), p("sun.u")
        dd = -xs * math.sin(psi - a) + ys * math.cos(psi - a) - zeta * math.sin(a) - eta * math.cos(a) + u + us
        db = xs * math.sin(psi + a) - ys * math.cos(psi + a) - zeta * math.sin(a) + eta * math.cos(a) - u - us
        dr = xs * math.cos(psi) + ys * math.sin(psi) - zeta
    else:
        xr, yr, ur = p("ring.x"), p("ring.y"), p("ring.u")
        dd = -xr * math.sin(psi + a) + yr * math.cos(psi + a) + zeta * math.sin(a) - eta * math.cos(a) - u + ur
        db = xr * math.sin(psi - a) - yr * math.cos(psi - a) + zeta * math.sin(a) + eta * math.cos(a) + u - ur
        dr = zeta - xr * math.cos(psi) - yr * math.sin(psi)
    exported = tk[f"planet_{j}.{gear}.radial_closure_m"]
    assert np.max(np.abs(dr - exported)) < 1e-9, "radial approach differs from the exported one"
    assert np.max(np.abs(db + dd - 2 * math.sin(a) * dr)) < 1e-12
    return dd, db, dr


def reading(row):
    """`tied` (backlash 2 Delta tan a, the paper's relation) or `fixed` (Table 1's 0.482 mm)."""
    return "fixed" if abs(fnum(row, "sun_mesh.backlash_mm") - 0.482) < 1e-9 else "tied"


def cycle_phase(tk, w):
    """Carrier cycle position in [0, 1) of the window's ticks, and the order that sorts it."""
    ph = np.mod(tk["carrier_angle_rad"][w] / (2 * math.pi), 1.0)
    return ph, np.argsort(ph, kind="stable")


def trace(ph, o, *cols, points=1000):
    """Columns over the carrier cycle, sorted by cycle position, thinned to about `points`."""
    step = max(1, len(o) // points)
    idx = o[::step]
    return [ph[idx].round(5).tolist()] + [(c[idx] / 1e3).round(3).tolist() for c in cols]


# ---------------------------------------------------------------- Figure 12
def measure12(tk, plan, row):
    w = window(tk, plan)
    wedged = np.array([tk[m + ".state"][w] == "wedged" for m in mesh_names()])
    closed = np.array([tk[m + ".radial_gap_closed"][w].astype(bool) for m in mesh_names()])
    return {
        "any_mesh_pct": 100 * wedged.any(axis=0).mean(),
        "mean_mesh_pct": 100 * wedged.mean(),
        "gap_closed_any_mesh_pct": 100 * closed.any(axis=0).mean(),
    }


def fig12(args, numbers):
    plan, got = cases(args, "fig12", measure12)
    res = {}
    for row, m in got:
        key = (reading(row), fnum(row, "sun_mesh.radial_gap_mm"))
        res.setdefault(key, []).append({"clearance_mm": fnum(row, "carrier_ring_bearing.clearance_mm"), **m})
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    styles = {0.05: ":", 0.5: "--", 0.75: "-"}
    table = {}
    for ax, rd, title in zip(
        axes,
        ("tied", "fixed"),
        ("backlash tied to the gap, b = 2 Δ tan α (paper)", "backlash fixed at 0.482 mm (Table 1)"),
    ):
        for (r, gap), pts in sorted(res.items()):
            if r != rd:
                continue
            pts.sort(key=lambda p: p["clearance_mm"])
            c = [p["clearance_mm"] for p in pts]
            ax.plot(c, [p["mean_mesh_pct"] for p in pts], "k" + styles[gap], marker="o", ms=3, label=f"Δ = {gap:.2f} mm")
            ax.plot(c, [p["any_mesh_pct"] for p in pts], styles[gap], color="tab:red", lw=0.8)
            table[f"{rd} gap {gap:.2f} mm"] = {**shape(pts), "points": pts}
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlabel("carrier-ring bearing clearance Δcr (mm)")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("wedging, % of a carrier cycle")
    axes[0].legend(title="black: mean over the 6 meshes\nred: at any mesh", fontsize=8, title_fontsize=8)
    fig.suptitle("Figure 12: tooth wedging against carrier-ring clearance, 34 Hz, gravity", fontsize=10)
    fig.tight_layout()
    save(fig, args, "fig12_wedging_vs_clearance.png")
    numbers["fig12"] = {"cases": len(got), "cpu_s": cpu_seconds(got), "curves": table}


def shape(pts):
    """Of the mean-over-meshes curve: point L (last clearance without
    wedging), point H (first clearance from which the curve stays within 1
    point of its end value), the end value, and whether it never falls."""
    v = [p["mean_mesh_pct"] for p in pts]
    c = [p["clearance_mm"] for p in pts]
    first_nonzero = next((i for i, vi in enumerate(v) if vi > 0), None)
    end = v[-1]
    return {
        "L_mm": c[first_nonzero - 1] if first_nonzero else None,
        "H_mm": next(c[i] for i in range(len(v)) if all(abs(x - end) <= 1.0 for x in v[i:])),
        "plateau_pct": end,
        "monotone": all(b >= a - 1.0 for a, b in zip(v, v[1:])),
    }


# ---------------------------------------------------------------- Figure 13
def measure13(tk, plan, row):
    w = window(tk, plan)
    res = {}
    for gear in ("sun", "ring"):
        a = ALPHA[gear]
        close, both, wedged = 0.0, 0.0, False
        for j in range(1, PLANETS + 1):
            dd, db, dr = deflections(tk, j, gear)
            close = max(close, dr[w].max())
            loaded = w & (dd > 0)
            if loaded.any():
                both = max(both, (db[loaded] / (2 * math.sin(a))).max())
            wedged |= bool((tk[f"planet_{j}.{gear}.state"][w] == "wedged").any())
        # Largest gap the radial approach closes (the paper's h^w); largest
        # gap at which both flanks carry load at once (the model's wedged
        # state), unbounded when the backlash alone lets both flanks touch.
        res[gear] = {"gap_closes_mm": 1e3 * close, "both_flanks_mm": math.inf if wedged else 1e3 * both}
    return res


def fig13(args, numbers):
    plan, got = cases(args, "fig13", measure13)
    table = {}
    for row, m in got:
        for gear in ("sun", "ring"):
            both = m[gear]["both_flanks_mm"]
            table.setdefault(f"{reading(row)} {gear}", []).append(
                {
                    "mesh_frequency_hz": fnum(row, "operating.mesh_frequency_hz"),
                    "gap_closes_mm": m[gear]["gap_closes_mm"],
                    # null: unbounded (both flanks touch through the backlash whatever the gap)
                    "both_flanks_mm": None if math.isinf(both) else both,
                }
            )
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, gear, title in zip(axes, ("sun", "ring"), ("sun-planet meshes", "ring-planet meshes")):
        for rd, col in (("tied", "k"), ("fixed", "tab:blue")):
            pts = sorted(table[f"{rd} {gear}"], key=lambda p: p["mesh_frequency_hz"])
            table[f"{rd} {gear}"] = pts
            fr = [p["mesh_frequency_hz"] for p in pts]
            lab = "b = 2 Δ tan α" if rd == "tied" else "b = 0.482 mm"
            ax.plot(fr, [p["gap_closes_mm"] for p in pts], "-", color=col, marker="o", ms=3, label=f"{lab}: gap closes (dR > Δ)")
            if rd == "tied":
                ax.plot(fr, [p["both_flanks_mm"] for p in pts], "--", color=col, marker="s", ms=3, label=f"{lab}: both flanks loaded")
        ax.axhline(0.562, color="gray", ls=":", label="design gap 0.562 mm")
        ax.set_xlabel("mesh frequency (Hz)")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("largest radial gap that still wedges (mm)")
    axes[0].legend(fontsize=7)
    fig.suptitle("Figure 13: largest wedging radial gap against mesh frequency, gravity, Δcr = 1 mm", fontsize=10)
    fig.tight_layout()
    save(fig, args, "fig13_max_gap.png")
    numbers["fig13"] = {
        "cases": len(got),
        "cpu_s": cpu_seconds(got),
        "frequencies_hz": sorted({p["mesh_frequency_hz"] for v in table.values() for p in v}),
        "min_gap_closes_mm": {k: min(p["gap_closes_mm"] for p in v) for k, v in table.items()},
        "curves": table,
    }
    return table


def measure13_grid(tk, plan, row):
    w = window(tk, plan)
    return {
        gear: bool(any(tk[f"planet_{j}.{gear}.radial_gap_closed"][w].astype(bool).any() for j in range(1, PLANETS + 1)))
        for gear in ("sun", "ring")
    }


def fig13_grid(args, numbers, table):
    """Direct runs on a grid of gaps (backlash tied) against the one-run value."""
    if not (SWEEPS / FILES["fig13_grid"]).is_file():
        return
    plan, got = cases(args, "fig13_grid", measure13_grid)
    checks = []
    for row, m in got:
        f = fnum(row, "operating.mesh_frequency_hz")
        for gear in ("sun", "ring"):
            pred = next(p for p in table[f"tied {gear}"] if p["mesh_frequency_hz"] == f)["gap_closes_mm"]
            checks.append(
                {"mesh_frequency_hz": f, "gear": gear, "gap_mm": fnum(row, "sun_mesh.radial_gap_mm"), "closes": m[gear], "predicted_max_mm": pred}
            )
    # A direct run closes its gap exactly when the gap is below the one-run maximum.
    agree = sum((c["gap_mm"] < c["predicted_max_mm"]) == c["closes"] for c in checks)
    numbers["fig13_grid"] = {"cases": len(got), "cpu_s": cpu_seconds(got), "agree": agree, "of": len(checks), "checks": checks}


# ---------------------------------------------------------- Figures 15, 16
def measure15(tk, plan, row):
    w = window(tk, plan)
    ph, o = cycle_phase(tk, w)
    e = {}
    for j in range(1, PLANETS + 1):
        g = lambda n: tk[f"planet_{j}.{n}"][w]  # noqa: E731
        e[f"planet_{j}"] = {
            "max_radial_bearing_kn": np.abs(g("bearing_radial_n")).max() / 1e3,
            "max_tangential_bearing_kn": np.abs(g("bearing_tangential_n")).max() / 1e3,
            "mean_tangential_bearing_kn": g("bearing_tangential_n").mean() / 1e3,
            "sun_drive_mean_kn": g("sun.drive_n").mean() / 1e3,
            "sun_drive_max_kn": g("sun.drive_n").max() / 1e3,
            "sun_back_max_kn": g("sun.back_n").max() / 1e3,
            "ring_drive_max_kn": g("ring.drive_n").max() / 1e3,
            "ring_back_max_kn": g("ring.back_n").max() / 1e3,
            "sun_wedged_pct": 100 * (g("sun.state") == "wedged").mean(),
            "ring_wedged_pct": 100 * (g("ring.state") == "wedged").mean(),
        }
        e[f"planet_{j}"]["trace"] = trace(
            ph,
            o,
            g("bearing_radial_n"),
            g("bearing_tangential_n"),
            g("sun.drive_n"),
            g("sun.back_n"),
            g("ring.drive_n"),
            g("ring.back_n"),
            1e3 * (g("sun.state") == "wedged"),
            1e3 * (g("ring.state") == "wedged"),
        )
    return e


def fig15_16(args, numbers):
    plan, got = cases(args, "fig15_16", measure15)
    data = {(reading(row), fnum(row, "sun_mesh.radial_gap_mm") < OUT_OF_REACH_MM): m for row, m in got}
    # Plots of the tied reading only: with Table 1's backlash the 0.90 mm gap
    # never closes, so "with" and "without" are the same run (see the numbers).
    for rd, tag in (("tied", ""),):
        bl = "b = 2 Δ tan α" if rd == "tied" else "b = 0.482 mm"
        # Figure 15: planet bearing forces (radial, tangential), with and without wedging.
        fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True, sharey="row")
        for col, wedging in enumerate((True, False)):
            for j, ls in zip(range(1, PLANETS + 1), ("-", "--", ":")):
                tr = data[(rd, wedging)][f"planet_{j}"]["trace"]
                axes[0, col].plot(tr[0], tr[1], "k" + ls, lw=1, label=f"planet {j}")
                axes[1, col].plot(tr[0], tr[2], "k" + ls, lw=1)
            axes[0, col].set_title(("with" if wedging else "without") + " tooth wedging", fontsize=9)
            axes[1, col].set_xlabel("carrier cycle")
        axes[0, 0].set_ylabel("radial bearing force (kN)")
        axes[1, 0].set_ylabel("tangential bearing force (kN)")
        axes[0, 0].legend(fontsize=8)
        for a in axes.flat:
            a.grid(alpha=0.3)
        fig.suptitle(f"Figure 15: planet bearing forces, Δ = 0.90 mm ({bl}), 34 Hz, constant mesh stiffness", fontsize=10)
        fig.tight_layout()
        save(fig, args, f"fig15_planet_bearing_forces{tag}.png")
        # Figure 16: tooth forces at the S-P and R-P meshes; o marks wedged instants.
        fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
        for col, wedging in enumerate((True, False)):
            for r, gear in enumerate(("sun", "ring")):
                ax = axes[r, col]
                for j, ls in zip(range(1, PLANETS + 1), ("-", "--", ":")):
                    tr = data[(rd, wedging)][f"planet_{j}"]["trace"]
                    k = 3 if gear == "sun" else 5
                    ax.plot(tr[0], tr[k], "k" + ls, lw=1, label=f"planet {j} drive")
                    ax.plot(tr[0], tr[k + 1], ls, color="tab:red", lw=1, label=f"planet {j} back")
                    wed = np.array(tr[7 if gear == "sun" else 8]) > 0
                    if wed.any():
                        ax.plot(np.array(tr[0])[wed], np.zeros(wed.sum()), "o", ms=2, color="tab:orange")
                ax.set_title(f"{'S-P' if gear == 'sun' else 'R-P'} meshes, {'with' if wedging else 'without'} wedging", fontsize=9)
                ax.grid(alpha=0.3)
        for a in axes[1]:
            a.set_xlabel("carrier cycle")
        for a in axes[:, 0]:
            a.set_ylabel("tooth force (kN)")
        axes[0, 0].legend(fontsize=6, ncol=2)
        fig.suptitle(f"Figure 16: tooth forces, Δ = 0.90 mm ({bl}); orange o: wedged", fontsize=10)
        fig.tight_layout()
        save(fig, args, f"fig16_tooth_forces{tag}.png")
    forces = {
        f"{rd} {'with' if wed else 'without'} wedging": {p: {k: v for k, v in e.items() if k != "trace"} for p, e in data[(rd, wed)].items()}
        for rd in ("tied", "fixed")
        for wed in (True, False)
    }
    numbers["fig15_16"] = {"cases": len(got), "cpu_s": cpu_seconds(got), "forces": forces}


# ---------------------------------------------------------------- Figure 10
def measure10(tk, plan, row):
    w = window(tk, plan)
    mag = tk["carrier_ring.bearing_magnitude_n"][w]
    ph, o = cycle_phase(tk, w)
    return {
        "max_kn": mag.max() / 1e3,
        "mean_kn": mag.mean() / 1e3,
        "contact_pct": 100 * (mag > 0).mean(),
        "trace": trace(ph, o, mag),
    }


def fig10(args, numbers):
    plan, got = cases(args, "fig10", measure10)
    pts = sorted(({"mesh_frequency_hz": fnum(row, "operating.mesh_frequency_hz"), **m} for row, m in got), key=lambda p: p["mesh_frequency_hz"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    tr = next(p for p in pts if p["mesh_frequency_hz"] == 34.0)["trace"]
    axes[0].plot(tr[0], tr[1], "k-", lw=1)
    axes[0].set_xlabel("carrier cycle")
    axes[0].set_ylabel("carrier-ring bearing force |F| (kN)")
    axes[0].set_title("over a carrier cycle at 34 Hz (the paper's Figure 10)", fontsize=9)
    fr = [p["mesh_frequency_hz"] for p in pts]
    axes[1].plot(fr, [p["max_kn"] for p in pts], "k-o", ms=3, label="largest |F| in a carrier cycle")
    axes[1].plot(fr, [p["mean_kn"] for p in pts], "k--s", ms=3, label="mean |F|")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("mesh frequency (Hz)")
    axes[1].set_ylabel("carrier-ring bearing force (kN)")
    axes[1].set_title("against mesh frequency (the issue's reading)", fontsize=9)
    axes[1].legend(fontsize=8)
    for a in axes:
        a.grid(alpha=0.3)
    fig.suptitle("Figure 10: carrier-ring bearing force, clearance 0.7 mm, gravity, Table 1-2 data", fontsize=10)
    fig.tight_layout()
    save(fig, args, "fig10_carrier_ring_force.png")
    for p in pts:
        del p["trace"]
    numbers["fig10"] = {
        "cases": len(got),
        "cpu_s": cpu_seconds(got),
        "at_34_hz": next(p for p in pts if p["mesh_frequency_hz"] == 34.0),
        "points": pts,
    }


def save(fig, args, name):
    path = Path(args.figures) / name
    fig.savefig(path, dpi=90)
    plt.close(fig)
    print(f"wrote {path} ({path.stat().st_size // 1024} KB)", flush=True)


def markdown(numbers):
    """The numbers table of docs/PAPER_STUDIES.md."""
    lines = ["# Paper studies: numbers", "", "Written by examples/paper_studies/paper_studies.py.", ""]
    if "fig12" in numbers:
        lines += ["## Figure 12", "", "| curve | L (mm) | H (mm) | plateau (% of cycle, mean over meshes) | never falls (by > 1 point) |", "|---|---|---|---|---|"]
        for k, v in numbers["fig12"]["curves"].items():
            lines.append(f"| {k} | {v['L_mm']} | {v['H_mm']} | {v['plateau_pct']:.1f} | {v['monotone']} |")
        lines += ["", "Wedged share of the analysed carrier cycle (%, mean over the six meshes; then at any mesh) against the clearance (mm):", "", "| curve | " + " | ".join(f"{p['clearance_mm']:g}" for p in next(iter(numbers["fig12"]["curves"].values()))["points"]) + " |"]
        lines.append("|---" * (1 + len(next(iter(numbers["fig12"]["curves"].values()))["points"])) + "|")
        for k, v in numbers["fig12"]["curves"].items():
            lines.append(f"| {k} | " + " | ".join(f"{p['mean_mesh_pct']:.1f}" for p in v["points"]) + " |")
        for k, v in numbers["fig12"]["curves"].items():
            lines.append(f"| {k}, at any mesh | " + " | ".join(f"{p['any_mesh_pct']:.1f}" for p in v["points"]) + " |")
        lines.append("")
    if "fig13" in numbers:
        lines += ["## Figure 13: largest radial gap that still wedges (mm)", "", "Backlash tied to the gap (b = 2 Δ tan α) unless marked b = 0.482; `inf`: unbounded.", "", "| f_m (Hz) | S-P closes | S-P both flanks | R-P closes | R-P both flanks | S-P closes, b = 0.482 | R-P closes, b = 0.482 | S-P both flanks, b = 0.482 | R-P both flanks, b = 0.482 |", "|---|---|---|---|---|---|---|---|---|"]
        c = numbers["fig13"]["curves"]
        for i, f in enumerate(numbers["fig13"]["frequencies_hz"]):
            g = lambda k, col: c[k][i][col] if c[k][i][col] is not None else math.inf  # noqa: E731
            lines.append(
                f"| {f:g} | {g('tied sun', 'gap_closes_mm'):.3f} | {g('tied sun', 'both_flanks_mm'):.3f} | "
                f"{g('tied ring', 'gap_closes_mm'):.3f} | {g('tied ring', 'both_flanks_mm'):.3f} | "
                f"{g('fixed sun', 'gap_closes_mm'):.3f} | {g('fixed ring', 'gap_closes_mm'):.3f} | "
                f"{g('fixed sun', 'both_flanks_mm'):.3f} | {g('fixed ring', 'both_flanks_mm'):.3f} |"
            )
        lines.append("")
    if "fig13_grid" in numbers:
        g = numbers["fig13_grid"]
        lines += [f"Direct-run check: {g['agree']} of {g['of']} (case, mesh) pairs agree with the one-run maximum.", ""]
    if "fig15_16" in numbers:
        lines += ["## Figures 15 and 16 (kN)", "", "| case | planet | max radial BF | max tangential BF | mean S-P drive | max S-P back | max R-P back | S-P wedged % | R-P wedged % |", "|---|---|---|---|---|---|---|---|---|"]
        for k, e in numbers["fig15_16"]["forces"].items():
            for p, v in e.items():
                lines.append(
                    f"| {k} | {p} | {v['max_radial_bearing_kn']:.1f} | {v['max_tangential_bearing_kn']:.1f} | {v['sun_drive_mean_kn']:.1f} | "
                    f"{v['sun_back_max_kn']:.1f} | {v['ring_back_max_kn']:.1f} | {v['sun_wedged_pct']:.1f} | {v['ring_wedged_pct']:.1f} |"
                )
        lines.append("")
    if "fig10" in numbers:
        lines += ["## Figure 10: carrier-ring bearing force (kN) over the analysed carrier cycle", "", "| f_m (Hz) | largest magnitude | mean magnitude | in contact (% of cycle) |", "|---|---|---|---|"]
        for p in numbers["fig10"]["points"]:
            lines.append(f"| {p['mesh_frequency_hz']:g} | {p['max_kn']:.1f} | {p['mean_kn']:.1f} | {p['contact_pct']:.1f} |")
        lines.append("")
    lines += ["## CPU (sum of the cases' wall times, s)", ""]
    for k, v in numbers.items():
        lines.append(f"- {k}: {v['cases']} cases, {v['cpu_s']:.1f} s")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=str(ROOT / "target" / "release" / "gearbox-sim"))
    ap.add_argument("--out", default=str(ROOT / "target" / "paper-studies"))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--only", default="fig12,fig13,fig15_16,fig10")
    ap.add_argument("--sweep", action="append", default=[], metavar="FIG=FILE", help="another sweep file for a figure (the tests' reduced ones)")
    ap.add_argument("--shard-cases", type=int, default=12, help="cases per shard: the bags on disk at once")
    ap.add_argument("--keep-bags", action="store_true", help="keep each case's bag after measuring it")
    args = ap.parse_args()
    args.sweep = dict(s.split("=", 1) for s in args.sweep)
    Path(args.figures).mkdir(parents=True, exist_ok=True)
    numbers_path = Path(args.figures) / "paper_studies_numbers.json"
    numbers = json.loads(numbers_path.read_text()) if numbers_path.is_file() else {}
    only = args.only.split(",")
    if "fig12" in only:
        fig12(args, numbers)
    if "fig13" in only:
        table = fig13(args, numbers)
        fig13_grid(args, numbers, table)
    if "fig15_16" in only:
        fig15_16(args, numbers)
    if "fig10" in only:
        fig10(args, numbers)
    numbers_path.write_text(json.dumps(numbers, indent=1, default=float) + "\n")
    (Path(args.figures) / "paper_studies_numbers.md").write_text(markdown(numbers))
    print(f"wrote {numbers_path}")


if __name__ == "__main__":
    main()

//! Scenarios (issue 13): each timeline entry does what it says, in the
//! output of `simulate --csv` and in the model; turbulence statistics; the
//! same seed gives the same bag; bad files are refused naming the entry and
//! the constraint; `run --scenario` applies a torque step (in a netns).

mod common;

use gearbox_sim::config::Config;
use gearbox_sim::model::{FaultKind, GearRef};
use gearbox_sim::ros::wire::ToothForces;
use gearbox_sim::scenario::{Player, Scenario};
use gearbox_sim::sim::{NoHandler, Simulation};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const TICK: f64 = 1e-3;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-scenario-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes `yaml` (and further files) into a fresh directory; the scenario's path.
fn scenario_file(name: &str, yaml: &str, files: &[(&str, &str)]) -> PathBuf {
    let d = tmp(name);
    for (f, text) in files {
        std::fs::write(d.join(f), text).unwrap();
    }
    let p = d.join("scenario.yaml");
    std::fs::write(&p, yaml).unwrap();
    p
}

fn run_ok(args: &[&str]) -> std::process::Output {
    let out = common::bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `simulate --scenario` to CSV: columns by name.
fn simulate_csv(scenario: &Path, duration: &str, extra: &[&str]) -> BTreeMap<String, Vec<f64>> {
    let csv = scenario.with_extension("csv");
    let mut args = vec![
        "simulate",
        "--scenario",
        scenario.to_str().unwrap(),
        "--duration",
        duration,
        "--csv",
        csv.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run_ok(&args);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    let mut cols: BTreeMap<String, Vec<f64>> = names.iter().map(|n| (n.clone(), Vec::new())).collect();
    for l in lines {
        for (n, v) in names.iter().zip(l.split(',')) {
            // Contact states are words; only numbers are kept.
            if let Ok(x) = v.parse::<f64>() {
                cols.get_mut(n).unwrap().push(x);
            }
        }
    }
    cols
}

/// The torque applied over the tick that ended at each row's time.
fn torque_rows(cols: &BTreeMap<String, Vec<f64>>) -> Vec<(f64, f64)> {
    cols["t_secs"]
        .iter()
        .copied()
        .zip(cols["carrier_torque_n_m"].iter().copied())
        .collect()
}

#[test]
fn torque_step_and_ramp_act_at_their_times_and_the_ramp_is_linear() {
    let p = scenario_file(
        "step-ramp",
        "seed: 1\ntimeline:\n  - torque_step: { at_s: 0.1, torque_n_m: 216000 }\n  - torque_ramp: { at_s: 0.2, duration_s: 0.1, to_n_m: 90000 }\n",
        &[],
    );
    let rows = torque_rows(&simulate_csv(&p, "0.4", &[]));
    assert_eq!(rows.len(), 400);
    for (t, q) in rows {
        // The tick ending at t started at t - tick and used the value then.
        let s = t - TICK;
        let expected = if s < 0.1 - 1e-9 {
            180e3
        } else if s < 0.2 - 1e-9 {
            216e3
        } else if s < 0.3 {
            216e3 + (90e3 - 216e3) * (s - 0.2) / 0.1
        } else {
            90e3
        };
        assert!((q - expected).abs() < 0.01, "t = {t}: {q} N m, expected {expected}");
    }
}

#[test]
fn torque_series_is_interpolated_from_the_csv_relative_to_the_scenario() {
    let p = scenario_file(
        "series",
        "seed: 1\ntimeline:\n  - torque_series: { at_s: 0.1, file: data/gust.csv }\n",
        &[],
    );
    std::fs::create_dir_all(p.parent().unwrap().join("data")).unwrap();
    std::fs::write(
        p.parent().unwrap().join("data/gust.csv"),
        "# a gust\nt_s,torque_n_m,note_x\n0.0,180000,a\n0.1,200000,b\n0.2,160000,c\n",
    )
    .unwrap();
    let rows = torque_rows(&simulate_csv(&p, "0.4", &[]));
    for (t, q) in rows {
        let s = t - TICK;
        let r = s - 0.1;
        let expected = if r < 0.0 {
            180e3
        } else if r < 0.1 {
            180e3 + 20e3 * r / 0.1
        } else if r < 0.2 {
            200e3 - 40e3 * (r - 0.1) / 0.1
        } else {
            160e3
        };
        assert!((q - expected).abs() < 0.05, "t = {t}: {q}, expected {expected}");
    }
}

fn config() -> Config {
    common::config_with(&[])
}

fn scenario_from(yaml: &str) -> Scenario {
    Scenario::from_text(Path::new("test.yaml"), yaml.to_string(), &config()).unwrap()
}

/// Mean, standard deviation and autocorrelation at lags (in samples).
fn stats(x: &[f64], lags: &[usize]) -> (f64, f64, Vec<f64>) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let acf = lags
        .iter()
        .map(|&l| x.iter().zip(&x[l..]).map(|(a, b)| (a - mean) * (b - mean)).sum::<f64>() / (x.len() - l) as f64 / var)
        .collect();
    (mean, var.sqrt(), acf)
}

#[test]
fn turbulence_has_the_given_std_and_correlation_time() {
    // 2000 s of ticks, 40000 correlation times: the sampling errors are
    // std(mean) = s sqrt(2 tau / T) = 0.7% of s, and about 0.5% on s and
    // on the autocorrelation; the tolerances are several times that.
    let tau = 0.05;
    let s = scenario_from(&format!(
        "seed: 3\ntimeline:\n  - turbulence: {{ at_s: 0, std_n_m: 9000, time_scale_s: {tau} }}\n"
    ));
    let mut p = Player::new(Arc::new(s), vec![], TICK);
    let x: Vec<f64> = (0..2_000_000)
        .map(|k| p.next_tick(k as f64 * TICK).carrier_torque_n_m)
        .collect();
    let lags = [25usize, 50, 100];
    let (mean, std, acf) = stats(&x, &lags);
    assert!((mean - 180e3).abs() < 0.03 * 9000.0, "mean {mean}");
    assert!((std / 9000.0 - 1.0).abs() < 0.02, "std {std}");
    for (l, r) in lags.iter().zip(&acf) {
        let expected = (-(*l as f64) * TICK / tau).exp();
        assert!((r - expected).abs() < 0.02, "lag {l}: {r} vs {expected}");
    }
    // Integral time scale: sum of the autocorrelation up to where it dies out.
    let (_, _, all) = stats(&x, &(0..400).collect::<Vec<_>>());
    let integral = (all.iter().sum::<f64>() - 0.5) * TICK;
    assert!((integral / tau - 1.0).abs() < 0.05, "integral time scale {integral}");

    // Intensity: a fraction of the deterministic torque, following it.
    let s = scenario_from(
        "seed: 4\ntimeline:\n  - turbulence: { at_s: 0, intensity: 0.1, time_scale_s: 0.02 }\n  - torque_step: { at_s: 200, torque_n_m: 90000 }\n",
    );
    let mut p = Player::new(Arc::new(s), vec![], TICK);
    let x: Vec<f64> = (0..400_000)
        .map(|k| p.next_tick(k as f64 * TICK).carrier_torque_n_m)
        .collect();
    let (m1, s1, _) = stats(&x[..200_000], &[]);
    let (m2, s2, _) = stats(&x[200_000..], &[]);
    assert!(
        (m1 - 180e3).abs() < 300.0 && (s1 / 18e3 - 1.0).abs() < 0.03,
        "{m1} {s1}"
    );
    assert!((m2 - 90e3).abs() < 150.0 && (s2 / 9e3 - 1.0).abs() < 0.03, "{m2} {s2}");
}

#[test]
fn turbulence_in_simulate_output_and_seeds() {
    let yaml = "seed: 11\ntimeline:\n  - turbulence: { at_s: 0, std_n_m: 18000, time_scale_s: 0.02 }\n";
    let p = scenario_file("turb-sim", yaml, &[]);
    let cols = simulate_csv(&p, "4", &[]);
    let q = &cols["carrier_torque_n_m"];
    // 200 correlation times: std(mean) = 7% of s, std(s) about 5%.
    let (mean, std, acf) = stats(q, &[20]);
    assert!((mean - 180e3).abs() < 0.25 * 18e3, "mean {mean}");
    assert!((std / 18e3 - 1.0).abs() < 0.15, "std {std}");
    assert!((acf[0] - (-1.0f64).exp()).abs() < 0.12, "acf at tau {}", acf[0]);
    // The same seed again: the same torque to the digit; --seed replaces it.
    assert_eq!(&simulate_csv(&p, "0.5", &[])["carrier_torque_n_m"][..], &q[..500]);
    let other = simulate_csv(&p, "0.5", &["--seed", "12"]);
    assert_ne!(&other["carrier_torque_n_m"][..], &q[..500]);
}

/// Every message of a bag: (topic, log time, data), plus its metadata and attachments.
type Bag = (
    Vec<(String, u64, Vec<u8>)>,
    BTreeMap<String, String>,
    Vec<(String, Vec<u8>)>,
);

fn read_bag(dir: &Path) -> Bag {
    let (mut msgs, mut meta, mut att) = (Vec::new(), BTreeMap::new(), Vec::new());
    for f in gearbox_sim::record::bag_files(dir).unwrap() {
        let buf = std::fs::read(f).unwrap();
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            msgs.push((m.channel.topic.clone(), m.log_time, m.data.into_owned()));
        }
        let s = mcap::Summary::read(&buf).unwrap().unwrap();
        for i in &s.metadata_indexes {
            let m = mcap::read::metadata(&buf, i).unwrap();
            if m.name == "gearbox_sim" {
                meta = m.metadata;
            }
        }
        for i in &s.attachment_indexes {
            let a = mcap::read::attachment(&buf, i).unwrap();
            att.push((a.name.clone(), a.data.into_owned()));
        }
    }
    (msgs, meta, att)
}

fn simulate_bag(scenario: &Path, dir: &Path, extra: &[&str]) -> Bag {
    let _ = std::fs::remove_dir_all(dir);
    let mut args = vec![
        "simulate",
        "--scenario",
        scenario.to_str().unwrap(),
        "--output",
        dir.to_str().unwrap(),
        "--no-sync",
    ];
    args.extend_from_slice(extra);
    run_ok(&args);
    read_bag(dir)
}

#[test]
fn same_seed_gives_identical_bags_and_the_bag_carries_the_scenario() {
    let yaml = "seed: 5\nduration_s: 0.3\ntimeline:\n  - turbulence: { at_s: 0, std_n_m: 20000, time_scale_s: 0.05 }\n  - torque_series: { at_s: 0.1, file: s.csv }\n";
    let csv = "t_s,torque_n_m\n0,180000\n0.1,220000\n";
    let p = scenario_file("bags", yaml, &[("s.csv", csv)]);
    let d = p.parent().unwrap();
    // Same bag names (rosbag2's metadata names the files), different parents.
    let (a, b, c) = (d.join("a/bag"), d.join("b/bag"), d.join("c/bag"));
    let bag_a = simulate_bag(&p, &a, &[]);
    let bag_b = simulate_bag(&p, &b, &[]);
    // Six topics a tick (tooth_contacts among them), plus the latched faults message.
    assert_eq!(bag_a.0.len(), 300 * 7 + 1, "the scenario's duration_s");
    assert!(bag_a == bag_b, "two runs of one scenario and seed differ");
    // Byte for byte, too: nothing in the files depends on the wall clock.
    for (fa, fb) in gearbox_sim::record::bag_files(&a)
        .unwrap()
        .iter()
        .zip(gearbox_sim::record::bag_files(&b).unwrap().iter())
    {
        assert!(
            std::fs::read(fa).unwrap() == std::fs::read(fb).unwrap(),
            "{}",
            fa.display()
        );
    }
    let bag_c = simulate_bag(&p, &c, &["--seed", "6"]);
    let differ = bag_a.0.iter().zip(&bag_c.0).filter(|(x, y)| x != y).count();
    assert!(
        differ > 1000,
        "another seed must give another run ({differ} messages differ)"
    );
    // Reproducible from the bag alone.
    let (_, meta, att) = &bag_a;
    assert_eq!(meta["gearbox_sim.seed"], "5");
    assert_eq!(meta["gearbox_sim.scenario_yaml"], yaml);
    assert_eq!(meta["gearbox_sim.scenario_file"], p.display().to_string());
    assert_eq!(bag_c.1["gearbox_sim.seed"], "6");
    let att: BTreeMap<&str, &[u8]> = att.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect();
    assert_eq!(att["gearbox_sim/scenario.yaml"], yaml.as_bytes());
    assert_eq!(att["gearbox_sim/scenario/s.csv"], csv.as_bytes());
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn aero_entries_switch_the_aero_loads() {
    let p = scenario_file(
        "aero",
        "seed: 1\ntimeline:\n  - aero: { at_s: 0.2, enabled: true }\n  - aero: { at_s: 0.5, enabled: false }\n",
        &[],
    );
    let with = simulate_csv(&p, "0.6", &[]);
    let none = scenario_file("no-aero", "seed: 1\ntimeline: []\n", &[]);
    let without = simulate_csv(&none, "0.6", &[]);
    let on = scenario_file(
        "aero-on",
        "seed: 1\ntimeline:\n  - aero: { at_s: 0.0, enabled: true }\n",
        &[],
    );
    let always = simulate_csv(&on, "0.6", &[]);
    // (The carrier-ring bearing's 1 mm clearance stays open: planet 1's bearing carries the change.)
    let f = "planet_1.bearing_radial_n";
    // Identical until the switch (the tick that starts at 0.2 s is the first with aero).
    assert_eq!(&with[f][..200], &without[f][..200]);
    assert_ne!(&with[f][200..210], &without[f][200..210]);
    // The mean aero force (41.5 kN on the carrier) shows in the carrier-ring
    // bearing: the run switched on approaches the run with aero from the start.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (w, wo, a) = (
        mean(&with[f][350..500]),
        mean(&without[f][350..500]),
        mean(&always[f][350..500]),
    );
    assert!((w - wo).abs() > 100.0, "aero on: {w} vs off {wo}");
    assert!(
        (w - a).abs() < 0.5 * (w - wo).abs(),
        "aero on at 0.2 s: {w}, from the start {a}, off {wo}"
    );
}

/// Runs `ticks` ticks of `cfg` under scenario `yaml`, calling `each` after every tick.
fn play(cfg: &Config, yaml: &str, ticks: u64, mut each: impl FnMut(&Simulation, f64)) {
    let s = Scenario::from_text(Path::new("test.yaml"), yaml.to_string(), cfg).unwrap();
    let mut sim = Simulation::new(cfg).unwrap();
    let mut p = Player::new(Arc::new(s), cfg.faults.clone(), sim.tick_secs());
    for _ in 0..ticks {
        let start = sim.t_secs();
        p.apply(&mut sim).unwrap();
        sim.advance_tick(&mut NoHandler).unwrap();
        each(&sim, start);
    }
}

#[test]
fn fault_onset_and_growth_reach_the_model_piecewise_constant() {
    let cfg = config();
    let yaml = "seed: 1\ngrowth_update_s: 0.02\ntimeline:\n  - fault: { at_s: 0.05, name: c, kind: crack, gear: sun, tooth: 3, severity: 0.1 }\n  - fault_growth: { at_s: 0.1, fault: c, duration_s: 0.1, to_severity: 0.5 }\n";
    let mut seen = Vec::new();
    play(&cfg, yaml, 250, |sim, start| {
        let f = sim.model().faults();
        assert_eq!(f.len(), 1);
        assert_eq!(
            f[0].kind,
            FaultKind::Crack {
                gear: GearRef::Sun,
                tooth: 3
            }
        );
        assert_eq!(f[0].onset_secs, 0.05);
        seen.push((start, f[0].severity));
    });
    for (start, sev) in seen {
        // Updated every 20 ms to the value at the update instant.
        let slot = ((start + 1e-9) / 0.02).floor() * 0.02;
        let expected = if slot < 0.1 {
            0.1
        } else {
            0.1 + 0.4 * ((slot - 0.1) / 0.1).min(1.0)
        };
        assert!(
            (sev - expected).abs() < 1e-12,
            "tick at {start}: severity {sev}, expected {expected}"
        );
    }
    // And the crack acts: the sun-mesh forces leave the healthy run at its onset.
    let p = scenario_file("crack", yaml, &[]);
    let cracked = simulate_csv(&p, "0.3", &[]);
    let healthy = simulate_csv(&scenario_file("healthy", "seed: 1\ntimeline: []\n", &[]), "0.3", &[]);
    let f = "planet_1.sun.drive_n";
    assert_eq!(&cracked[f][..50], &healthy[f][..50], "no change before the onset");
    assert_ne!(
        &cracked[f][50..],
        &healthy[f][50..],
        "the crack must change the sun mesh"
    );
}

/// `run` warms a growing fault's regimes only as far as the next update of
/// the list (`Player::next_fault_change_secs`): that must be when the list
/// does change next, and infinity when its next update slot changes nothing.
/// Past a growth's last update the copy runs on (`Player::changes_after`
/// false): that must be exactly where no change follows at the next slot.
#[test]
fn the_next_fault_change_is_the_next_update_that_changes_the_list() {
    let cfg = config();
    for yaml in [
        "seed: 1\ngrowth_update_s: 0.02\ntimeline:\n  - fault: { at_s: 0.05, name: c, kind: crack, gear: sun, tooth: 3, severity: 0.1 }\n  - fault_growth: { at_s: 0.1, fault: c, duration_s: 0.1, to_severity: 0.5 }\n",
        "seed: 1\ntimeline:\n  - fault: { at_s: 0.05, name: c, kind: crack, gear: sun, tooth: 3, severity: 0.1 }\n  - fault_growth: { at_s: 0.1, fault: c, duration_s: 0.1, to_severity: 0.5 }\n",
    ] {
        let s = Scenario::from_text(Path::new("test.yaml"), yaml.to_string(), &cfg).unwrap();
        let mut sim = Simulation::new(&cfg).unwrap();
        let mut p = Player::new(Arc::new(s), cfg.faults.clone(), sim.tick_secs());
        // Per tick: its start, whether it changed the list, the prediction,
        // and whether a change follows the predicted one.
        let mut ticks = Vec::new();
        for _ in 0..260 {
            let t = sim.t_secs();
            let changed = p.apply(&mut sim).unwrap().faults_changed;
            let next = p.next_fault_change_secs(t);
            ticks.push((t, changed, next, next.is_finite() && p.changes_after(next)));
            sim.advance_tick(&mut NoHandler).unwrap();
        }
        let slot = if yaml.contains("growth_update_s") { 0.02 } else { sim.tick_secs() };
        let (mut finite, mut last) = (0, 0);
        for (i, &(t, _, next, more)) in ticks.iter().enumerate().skip(1) {
            let actual = ticks[i + 1..].iter().find(|x| x.1).map(|x| x.0);
            if next.is_finite() {
                finite += 1;
                let a = actual.expect("a change was predicted");
                assert!((a - next).abs() < 1e-9, "{yaml}: at {t} predicted {next}, changed at {a}");
                let then = ticks.iter().find(|x| x.1 && x.0 > a + 1e-9).map(|x| x.0);
                let follows = then.is_some_and(|b| (b - (a + slot)).abs() < 1e-9);
                assert_eq!(more, follows, "{yaml}: at {t}, after the change at {a} the next is at {then:?}");
                last += usize::from(!more);
            } else if let Some(a) = actual {
                // Nothing at the next slot: the next change is later.
                assert!(a > t + slot + 1e-9, "{yaml}: at {t} none predicted, changed at {a}");
            }
        }
        assert!(finite > 50, "{yaml}: {finite} predictions");
        assert!(last >= 1, "{yaml}: the growth's last update never predicted");
    }
}

/// Issue 12 (the first update of a growth): `next_fault_change` looks one
/// update slot ahead, so a growth that begins later, after the onset, was
/// met unannounced. `Player::later_fault_change` finds it: the first update
/// at which the list does change (a step's start, a ramp's next slot), and
/// the list then.
#[test]
fn the_later_fault_change_is_the_first_update_of_a_growth_to_come() {
    let cfg = config();
    for (growth, first_change) in [("duration_s: 0.1", 0.12), ("duration_s: 0.0", 0.1)] {
        let yaml = format!(
            "seed: 1\ngrowth_update_s: 0.02\ntimeline:\n  - fault: {{ at_s: 0.05, name: c, kind: crack, gear: sun, tooth: 3, severity: 0.1 }}\n  - fault_growth: {{ at_s: 0.1, fault: c, {growth}, to_severity: 0.5 }}\n"
        );
        let s = Arc::new(Scenario::from_text(Path::new("test.yaml"), yaml.clone(), &cfg).unwrap());
        let mut sim = Simulation::new(&cfg).unwrap();
        let mut p = Player::new(s.clone(), cfg.faults.clone(), sim.tick_secs());
        // The first tick hands the list over.
        assert!(p.apply(&mut sim).unwrap().faults_changed);
        sim.advance_tick(&mut NoHandler).unwrap();
        let (at, list) = p.later_fault_change(sim.t_secs()).expect("a growth to come");
        assert!((at - first_change).abs() < 1e-9, "{growth}: predicted {at}");
        assert_eq!(p.next_fault_change(sim.t_secs()), None, "{growth}: not the next slot's");
        loop {
            let t = sim.t_secs();
            if p.apply(&mut sim).unwrap().faults_changed {
                assert!((t - at).abs() < 1e-9, "{growth}: changed at {t}, predicted {at}");
                assert_eq!(p.faults(), &list[..], "{growth}");
                break;
            }
            assert!(t < at + 1e-9, "{growth}: no change by {t}");
            sim.advance_tick(&mut NoHandler).unwrap();
        }
        // Under way, and no other growth to come.
        assert_eq!(p.later_fault_change(sim.t_secs()), None, "{growth}");
        // Growth every tick: not looked for.
        let every_tick = yaml.replace("growth_update_s: 0.02\n", "");
        let s = Scenario::from_text(Path::new("test.yaml"), every_tick, &cfg).unwrap();
        let mut sim = Simulation::new(&cfg).unwrap();
        let mut p = Player::new(Arc::new(s), cfg.faults.clone(), sim.tick_secs());
        p.apply(&mut sim).unwrap();
        assert_eq!(p.later_fault_change(sim.t_secs()), None, "{growth}, every tick");
    }
}

#[test]
fn clearance_changes_ramp_the_bearing_clearance() {
    let cfg = config();
    let yaml = "seed: 1\ntimeline:\n  - clearance: { at_s: 0.1, bearing: carrier_ring, clearance_mm: 0.5, duration_s: 0.1, severity: 0.2 }\n  - clearance: { at_s: 0.3, bearing: planet, planet: 1, clearance_mm: 0.05 }\n";
    let mut last = (0.0, 0.0);
    play(&cfg, yaml, 350, |sim, start| {
        let f = sim.model().faults();
        let cr = f.iter().find(|f| f.name == "clearance.carrier_ring").unwrap();
        let FaultKind::CarrierRingClearance { clearance_m } = cr.kind else {
            panic!("{cr:?}")
        };
        // From the configured 1.0 mm to 0.5 mm over 0.1 s.
        let expected = 1e-3 - 0.5e-3 * ((start - 0.1) / 0.1).clamp(0.0, 1.0);
        assert!((clearance_m - expected).abs() < 1e-12, "{start}: {clearance_m}");
        assert_eq!(cr.onset_secs, 0.1);
        last = (clearance_m, cr.severity);
        let p = f.iter().find(|f| f.name == "clearance.planet_1").unwrap();
        assert_eq!(p.onset_secs, 0.3);
        if start >= 0.3 - 1e-9 {
            // A step at its onset (before it, the fault is not in force yet).
            let FaultKind::PlanetBearingWear { planet: 1, clearance_m } = p.kind else {
                panic!("{p:?}")
            };
            assert!((clearance_m - 0.05e-3).abs() < 1e-15, "{clearance_m}");
        }
    });
    assert_eq!(last, (0.5e-3, 0.2));
}

/// `simulate --scenario F` fails; its stderr.
fn refused(name: &str, yaml: &str, files: &[(&str, &str)]) -> String {
    let p = scenario_file(name, yaml, files);
    let out = common::bin()
        .args(["simulate", "--duration", "0.01", "--scenario", p.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success(), "{name} must be refused");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// (name, scenario, further files, what the error must say)
type BadCase = (
    &'static str,
    &'static str,
    &'static [(&'static str, &'static str)],
    &'static [&'static str],
);

#[test]
fn bad_scenarios_are_refused_naming_the_entry_and_the_constraint() {
    let cases: [BadCase; 12] = [
        (
            "order",
            "seed: 1\ntimeline:\n  - torque_step: { at_s: 2, torque_n_m: 1 }\n  - aero: { at_s: 1, enabled: true }\n",
            &[],
            &["timeline[1] (aero at 1 s)", "at_s = 1 is before the previous entry's 2 s"],
        ),
        (
            "unknown-key",
            "seed: 1\ntimeline:\n  - torque_ramp: { at_s: 1, duration_s: 1, to_nm: 5 }\n",
            &[],
            &["timeline[0].torque_ramp", "unknown field `to_nm`", "line 3"],
        ),
        (
            "unknown-top",
            "seed: 1\nsed: 2\ntimeline: []\n",
            &[],
            &["unknown field `sed`"],
        ),
        (
            "unknown-entry",
            "seed: 1\ntimeline:\n  - torque_jump: { at_s: 1 }\n",
            &[],
            &["timeline[0]", "unknown variant `torque_jump`"],
        ),
        (
            "tooth-99",
            "seed: 1\ntimeline:\n  - fault: { at_s: 1, name: c, kind: crack, gear: sun, tooth: 99, severity: 0.2 }\n",
            &[],
            &["timeline[0] (fault at 1 s)", "tooth 99 of the sun does not exist (it has 16 teeth"],
        ),
        (
            "negative-duration",
            "seed: 1\ntimeline:\n  - torque_ramp: { at_s: 1, duration_s: -2, to_n_m: 5 }\n",
            &[],
            &["timeline[0] (torque_ramp at 1 s)", "duration_s = -2: must be > 0"],
        ),
        (
            "negative-growth",
            "seed: 1\ntimeline:\n  - fault: { at_s: 1, name: c, kind: crack, gear: sun, tooth: 1, severity: 0.2 }\n  - fault_growth: { at_s: 2, fault: c, duration_s: -1, to_severity: 0.3 }\n",
            &[],
            &["timeline[1] (fault_growth at 2 s)", "duration_s = -1: must be >= 0"],
        ),
        (
            "nan",
            "seed: 1\ntimeline:\n  - torque_step: { at_s: 1, torque_n_m: .nan }\n",
            &[],
            &["timeline[0] (torque_step at 1 s)", "torque_n_m = NaN: must be a finite number"],
        ),
        (
            "missing-csv",
            "seed: 1\ntimeline:\n  - torque_series: { at_s: 0.5, file: nowhere.csv }\n",
            &[],
            &["timeline[0] (torque_series at 0.5 s)", "cannot read torque series", "nowhere.csv", "No such file or directory (os error 2)"],
        ),
        (
            "bad-csv",
            "seed: 1\ntimeline:\n  - torque_series: { at_s: 0, file: s.csv }\n",
            &[("s.csv", "t_s,torque_n_m\n0,1\n0.5,2\n0.4,3\n")],
            &["s.csv: line 4: t_s = 0.4 is not after the previous row's 0.5"],
        ),
        (
            "unknown-fault",
            "seed: 1\ntimeline:\n  - fault_growth: { at_s: 2, fault: c, duration_s: 1, to_severity: 0.3 }\n",
            &[],
            &["timeline[0] (fault_growth at 2 s)", "no fault named `c`"],
        ),
        (
            "severity",
            "seed: 1\ntimeline:\n  - fault: { at_s: 1, name: c, kind: crack, gear: sun, tooth: 1, severity: 0.2 }\n  - fault_growth: { at_s: 2, fault: c, duration_s: 1, to_severity: 1.5 }\n",
            &[],
            &["timeline[1] (fault_growth at 2 s)", "to_severity = 1.5: must be in [0, 1)"],
        ),
    ];
    for (name, yaml, files, expected) in cases {
        let err = refused(name, yaml, files);
        assert!(
            err.contains("scenario ") && err.contains("scenario.yaml"),
            "{name}: {err}"
        );
        for e in expected {
            assert!(err.contains(e), "{name}: `{e}` not in: {err}");
        }
    }
    // A missing scenario file: the file and the OS cause.
    let out = common::bin()
        .args(["simulate", "--duration", "0.01", "--scenario", "/nonexistent/s.yaml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("cannot read scenario /nonexistent/s.yaml") && err.contains("No such file or directory"),
        "{err}"
    );
}

/// Mean net sun-mesh force over all planets of the messages in `[t0, t1)`.
fn mean_sun_force(msgs: &[(String, u64, Vec<u8>)], t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = msgs
        .iter()
        .filter(|(topic, t, _)| topic.ends_with("/tooth_forces") && (*t as f64) >= t0 * 1e9 && (*t as f64) < t1 * 1e9)
        .map(|(_, _, d)| {
            let (m, _) = cdr_encoding::from_bytes::<ToothForces, byteorder::LittleEndian>(&d[4..]).unwrap();
            m.sun_drive_force_n
                .iter()
                .zip(&m.sun_back_force_n)
                .map(|(a, b)| a - b)
                .sum::<f64>()
        })
        .collect();
    assert!(!v.is_empty());
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn run_applies_a_scenario_torque_step_in_real_time() {
    if common::reexec_in_netns("run_applies_a_scenario_torque_step_in_real_time") {
        return;
    }
    let p = scenario_file(
        "run-step",
        "seed: 1\nduration_s: 1.0\ntimeline:\n  - torque_step: { at_s: 0.5, torque_n_m: 270000 }\n",
        &[],
    );
    let dir = p.parent().unwrap().join("bag");
    let out = common::bin()
        .args([
            "run",
            "--quiet",
            "--scenario",
            p.to_str().unwrap(),
            "--record",
            dir.to_str().unwrap(),
            "--no-sync",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (msgs, meta, _) = read_bag(&dir);
    // The scenario's duration_s ended the run.
    let ticks = msgs.iter().filter(|m| m.0 == "/gearbox/tooth_forces").count();
    // (Samples the I/O side could not take in time are dropped and counted.)
    assert!((950..=1000).contains(&ticks), "{ticks} ticks recorded");
    assert_eq!(meta["gearbox_sim.seed"], "1");
    assert!(meta["gearbox_sim.scenario_yaml"].contains("torque_step"));
    // The net sun-mesh force follows the torque: x1.5 after the step.
    let before = mean_sun_force(&msgs, 0.2, 0.5);
    let after = mean_sun_force(&msgs, 0.7, 1.0);
    assert!((after / before - 1.5).abs() < 0.05, "sun force {before} N -> {after} N");
    // And matches the same scenario run by `simulate` (one physics, two drivers).
    let sim_dir = p.parent().unwrap().join("sim-bag");
    let (sim_msgs, _, _) = simulate_bag(&p, &sim_dir, &[]);
    let sim_after = mean_sun_force(&sim_msgs, 0.7, 1.0);
    assert!(
        (after / sim_after - 1.0).abs() < 1e-3,
        "run {after} vs simulate {sim_after}"
    );
    let _ = std::fs::remove_dir_all(p.parent().unwrap());
}

/// Regression (the bag is written on its own thread): a fault change at a
/// tick that `--record-rate-hz` does not record still reaches the bag, at
/// its own stamp, exactly as with every tick recorded.
#[test]
fn fault_changes_between_recorded_ticks_are_recorded() {
    let yaml = "seed: 1\nduration_s: 0.1\ngrowth_update_s: 0.0155\ntimeline:\n  - fault: { at_s: 0.003, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.1 }\n  - fault_growth: { at_s: 0.003, fault: c, duration_s: 0.09, to_severity: 0.5 }\n";
    let p = scenario_file("sparse_faults", yaml, &[]);
    let d = p.parent().unwrap();
    let faults = |bag: &Bag| -> Vec<(u64, Vec<u8>)> {
        bag.0
            .iter()
            .filter(|(t, ..)| t.ends_with("/faults"))
            .map(|(_, at, data)| (*at, data.clone()))
            .collect()
    };
    let every = simulate_bag(&p, &d.join("every"), &[]);
    let sparse = simulate_bag(&p, &d.join("sparse"), &["--record-rate-hz", "100"]);
    let (fe, fs) = (faults(&every), faults(&sparse));
    // The start, the onset and the growth updates.
    assert!(fe.len() >= 6, "{} faults messages", fe.len());
    assert!(
        fe.iter().any(|(t, _)| (t / 1_000_000) % 10 != 0),
        "a change off the 10 ms recording grid is what this test is about"
    );
    assert_eq!(fe, fs, "the faults topic must not depend on the record rate");
    // 10 recorded ticks of 7 topics (the 6 telemetry ones and vibration), plus the faults messages.
    assert_eq!(sparse.0.len(), 10 * 7 + fs.len());
    let _ = std::fs::remove_dir_all(d);
}

/// The faults messages of a bag, decoded, in log order.
fn fault_states(bag: &Bag) -> Vec<gearbox_sim::ros::faults::FaultState> {
    bag.0
        .iter()
        .filter(|(t, ..)| t.ends_with("/faults"))
        .map(|(_, _, d)| {
            cdr_encoding::from_bytes::<_, byteorder::LittleEndian>(&d[4..])
                .unwrap()
                .0
        })
        .collect()
}

/// Regression: `run --scenario` published the configured faults only, at
/// the start, and never the scenario's (its list, onsets, growth): the
/// faults topic, ground truth, said "no fault" while a crack grew. It now
/// carries what `simulate` records for the same scenario, message for
/// message (the stamps are simulation time in both).
#[test]
fn run_publishes_the_scenario_faults_as_simulate_records_them() {
    if common::reexec_in_netns("run_publishes_the_scenario_faults_as_simulate_records_them") {
        return;
    }
    let yaml = "seed: 1\nduration_s: 1.0\ngrowth_update_s: 0.25\ntimeline:\n  - fault: { at_s: 0.2, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.1 }\n  - fault_growth: { at_s: 0.2, fault: c, duration_s: 0.6, to_severity: 0.4 }\n";
    let p = scenario_file("run-faults", yaml, &[]);
    let dir = p.parent().unwrap().join("bag");
    let out = common::bin()
        .args(["run", "--quiet", "--scenario", p.to_str().unwrap()])
        .args(["--record", dir.to_str().unwrap(), "--no-sync"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let run = fault_states(&read_bag(&dir));
    let simulated = fault_states(&simulate_bag(&p, &p.parent().unwrap().join("sim-bag"), &[]));
    // The start (the crack pending), then each growth update.
    assert!(run.len() >= 4, "{} faults messages: {run:?}", run.len());
    let first = &run[0];
    assert_eq!((first.header.stamp.sec, first.header.stamp.nanosec), (0, 0));
    assert_eq!(first.faults.len(), 1, "{first:?}");
    assert_eq!((first.faults[0].name.as_str(), first.faults[0].onset_s), ("c", 0.2));
    let last = run.last().unwrap();
    assert!(last.faults[0].severity > 0.3, "{last:?}");
    assert_eq!(run, simulated, "run and simulate disagree on the ground truth");
    let _ = std::fs::remove_dir_all(p.parent().unwrap());
}

/// `run --no-record` with `args` (in the netns): the report's regimes
/// taken from the warmer and built between ticks.
fn run_regimes(report: &Path, args: &[&str]) -> (u64, u64) {
    let out = common::bin()
        .args([
            "run",
            "--quiet",
            "--no-record",
            "--report-json",
            report.to_str().unwrap(),
        ])
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(report).unwrap()).unwrap();
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("no {k} in {r}"));
    (n("warmed_regimes"), n("regimes_built"))
}

/// The body of test `test`: `run --scenario` with `yaml`, in the test's
/// network namespace, takes at least `min_warmed` regimes from the warmer
/// and builds at most `max_built` between ticks.
fn assert_run_warms(test: &str, name: &str, yaml: &str, min_warmed: u64, max_built: u64) {
    if common::reexec_in_netns(test) {
        return;
    }
    let p = scenario_file(name, yaml, &[]);
    let (warmed, built) = run_regimes(&p.with_extension("json"), &["--scenario", p.to_str().unwrap()]);
    assert!(
        warmed >= min_warmed && built <= max_built,
        "{warmed} regimes warmed ahead, {built} built between ticks"
    );
    let _ = std::fs::remove_dir_all(p.parent().unwrap());
}

/// A scenario's tooth fault is warmed before its onset: the start-up
/// prewarm runs with the scenario's fault list (set after it, the list
/// threw the prewarm away at the first tick), and the regimes of an onset
/// past the prewarm's 10 s are built ahead on the warmer's thread. Before,
/// a crack at 11 s had all its 243 regimes built between ticks, after the
/// onset, in real time.
#[test]
fn run_builds_a_scenario_crack_s_regimes_before_its_onset() {
    if common::reexec_in_netns("run_builds_a_scenario_crack_s_regimes_before_its_onset") {
        return;
    }
    let yaml = "seed: 1\nduration_s: 12.0\ntimeline:\n  - fault: { at_s: 11.0, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.3 }\n";
    let p = scenario_file("run-warm", yaml, &[]);
    // 6 s of wall time; the warm-up needs well under one.
    let (warmed, built) = run_regimes(
        &p.with_extension("json"),
        &[
            "--scenario",
            p.to_str().unwrap(),
            "--ros-args",
            "-p",
            "simulation.real_time_factor:=2.0",
        ],
    );
    assert!(
        warmed >= 200,
        "{warmed} regimes warmed ahead, {built} built between ticks"
    );
    assert!(
        built <= 20,
        "{built} regimes built between ticks, {warmed} warmed ahead"
    );
    let _ = std::fs::remove_dir_all(p.parent().unwrap());
}

/// A distributed fault's onset rebuilds the stepper (the elements change):
/// the warmer builds the regimes of the new elements ahead, with a copy on
/// which the fault acts already, from 2 s before the onset. Before, all 98
/// were built between ticks after a pin error's onset (13 overruns, max
/// lateness 3.9 ms, in one real-time run with 51.2 kHz sensors); with a
/// copy only from the onset on, 7 (here, in two runs) were; now 1.
#[test]
fn run_warms_the_regimes_after_a_distributed_fault_s_onset() {
    if common::reexec_in_netns("run_warms_the_regimes_after_a_distributed_fault_s_onset") {
        return;
    }
    let report = tmp("run-pin").join("report.json");
    let pin = "faults.p.kind:=pin_error faults.p.planet:=0 faults.p.tangential_mm:=0.02 faults.p.radial_mm:=0.0 faults.p.severity:=0.5 faults.p.onset_s:=1.0";
    let mut args = vec!["--duration", "4", "--ros-args"];
    for p in pin.split(' ') {
        args.extend(["-p", p]);
    }
    let (warmed, built) = run_regimes(&report, &args);
    assert!(
        warmed >= 30 && built <= 3,
        "{warmed} regimes warmed ahead, {built} built between ticks"
    );
    let _ = std::fs::remove_dir_all(report.parent().unwrap());
}

/// A growing crack changes the fault list at every update (0.1 s here),
/// and every change makes the regimes with the cracked tooth in contact
/// anew. The warmer ran each copy 10 s ahead, so it came back after several
/// more updates, for a list gone by, and nearly every such regime was built
/// between ticks (fault_growth.yaml in real time: 23 warmed, 449 built, 140
/// overruns, p99 lateness 1.2 ms; this test: 24 warmed, 195 built with
/// each copy cut at the next update). A copy now runs, during each
/// interval, with the next update's list (here 1065 warmed, 14 built).
#[test]
fn run_warms_a_growing_crack_s_regimes_up_to_each_update() {
    let yaml = "seed: 1\nduration_s: 4.0\ngrowth_update_s: 0.1\ntimeline:\n  - fault: { at_s: 0.2, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.1 }\n  - fault_growth: { at_s: 0.5, fault: c, duration_s: 3.0, to_severity: 0.5 }\n";
    assert_run_warms(
        "run_warms_a_growing_crack_s_regimes_up_to_each_update",
        "run-growth",
        yaml,
        200,
        60,
    );
}

/// Issue 12 (a growth's end, and a distributed onset during it): a crack
/// growing from 1 s to 2 s with the carrier-ring bearing wearing over the
/// same second. Past the last update, the warm-up started there came back
/// only after the run had met the final list's regimes; and the warm-up
/// started at the wear's onset (a rebuild of the elements) ran 10 s ahead
/// with the list of that moment, holding up the copy for the next update
/// behind it. 10, 17 and 18 regimes were built between ticks in three runs
/// (fault_growth.yaml: 24 and 37, with 4 and 12 overruns); now the copy for
/// the last update runs 2 s on, and an onset during a growth warms the next
/// update's list: 0, 1 and 0 (fault_growth.yaml: 1 in each of four runs).
#[test]
fn run_warms_past_a_growth_s_last_update_and_an_onset_during_it() {
    let yaml = "seed: 1\nduration_s: 2.6\ngrowth_update_s: 0.1\ntimeline:\n  - fault: { at_s: 0.2, name: c, kind: crack, gear: sun, tooth: 3, severity: 0.1 }\n  - fault_growth: { at_s: 1.0, fault: c, duration_s: 1.0, to_severity: 0.5 }\n  - clearance: { at_s: 1.0, bearing: carrier_ring, clearance_mm: 1.3, duration_s: 1.0, severity: 0.3 }\n";
    assert_run_warms(
        "run_warms_past_a_growth_s_last_update_and_an_onset_during_it",
        "run-growth-end",
        yaml,
        500,
        5,
    );
}

/// Issue 12 (the first update of a growth): a crack that grows in one step
/// 2.8 s after its onset. No update in progress announced that change, so
/// the regimes it makes were built between ticks until the warm-up started
/// at the change came back (5 to 13 in four runs); now they are warmed
/// ahead of it (`Player::later_fault_change`; none built in four runs).
#[test]
fn run_warms_the_first_update_of_a_growth_that_begins_later() {
    let yaml = "seed: 1\nduration_s: 3.6\ngrowth_update_s: 0.1\ntimeline:\n  - fault: { at_s: 0.2, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.1 }\n  - fault_growth: { at_s: 3.0, fault: c, duration_s: 0.0, to_severity: 0.4 }\n";
    assert_run_warms(
        "run_warms_the_first_update_of_a_growth_that_begins_later",
        "run-first-growth",
        yaml,
        300,
        2,
    );
}

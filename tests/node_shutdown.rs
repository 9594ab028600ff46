//! Issue 32: `run` ends, and ends when told to. At real-time factor 0
//! with a scenario fault it hung for good (the physics thread joined the
//! regime warmer, which waited to hand over a result nobody took), SIGTERM
//! did not end it, and at RTF 0 the bag kept a fraction of the ticks.
//! Each test starts the real binary inside a private network namespace
//! (its DDS participant never touches the host network).

mod common;
use common::reexec_in_netns;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// The scenario: a crack at 0.2 s that grows from 1.0 s to 1.5 s.
const SCENARIO: &str = "seed: 5\nduration_s: 2.0\ntimeline:\n  - fault: { at_s: 0.2, name: c, kind: crack, gear: sun, tooth: 4, severity: 0.1 }\n  - fault_growth: { at_s: 1.0, fault: c, duration_s: 0.5, to_severity: 0.3 }\n";

/// The telemetry topics the recorder writes for every published tick.
const PER_TICK: [&str; 6] = [
    "tooth_forces",
    "bearing_loads",
    "mesh_states",
    "state",
    "/clock",
    "tooth_contacts",
];

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gearbox-shutdown-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Kills the node of a failing test (a panic would leave it running).
struct KillOnPanic(u32);

impl Drop for KillOnPanic {
    fn drop(&mut self) {
        if std::thread::panicking() {
            unsafe {
                libc_kill(self.0 as i32, 9);
            }
        }
    }
}

/// Waits for `child` at most `secs`; kills it and fails if it is still there.
fn wait_at_most(child: &mut Child, secs: u64, what: &str) -> std::process::ExitStatus {
    let until = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running after {secs} s (killed)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn stderr_of(child: &mut Child) -> String {
    let mut s = String::new();
    use std::io::Read;
    child.stderr.take().unwrap().read_to_string(&mut s).unwrap();
    s
}

/// Per-tick topics and their message counts in the bag at `dir`.
fn tick_counts(dir: &Path) -> Vec<(String, u64)> {
    let info = gearbox_sim::record::info(dir).unwrap();
    assert!(info.is_complete(), "bag not finalised: {info:?}");
    PER_TICK
        .iter()
        .map(|t| {
            let topic = info
                .topics
                .iter()
                .find(|i| i.name == *t || i.name.ends_with(&format!("/{t}")))
                .unwrap_or_else(|| panic!("no topic {t} in {:?}", info.topics));
            (topic.name.clone(), topic.message_count)
        })
        .collect()
}

/// The command: it ends, and its bag holds every one of the 2000
/// ticks on every per-tick topic (at RTF 0 the run waits for the recorder).
#[test]
fn rtf0_with_a_scenario_fault_ends_with_every_tick_recorded() {
    if reexec_in_netns("rtf0_with_a_scenario_fault_ends_with_every_tick_recorded") {
        return;
    }
    let d = scratch("rtf0");
    std::fs::write(d.join("sc.yaml"), SCENARIO).unwrap();
    let mut child = common::bin()
        .current_dir(&d)
        .args([
            "run",
            "--scenario",
            "sc.yaml",
            "--duration",
            "2",
            "--quiet",
            "--record",
            "out",
        ])
        .args(["--ros-args", "-p", "simulation.real_time_factor:=0.0"])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let _kill = KillOnPanic(child.id());
    // It took 0.6-2.5 s here; it used never to end.
    let status = wait_at_most(&mut child, 120, "run at RTF 0 with a scenario fault");
    let err = stderr_of(&mut child);
    assert!(status.success(), "{status:?}: {err}");
    assert!(err.contains("2000 ticks, 0 overruns, 0 dropped samples"), "{err}");
    for (topic, n) in tick_counts(&d.join("out")) {
        assert_eq!(n, 2000, "{topic}: {n} of 2000 ticks recorded");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// SIGTERM ends the node, cleanly and with its bag finalised, from each
/// state: paused, as fast as possible with the recorder's queue full
/// (RTF 0), and with a long warm-up in flight on the regime warmer.
#[test]
fn sigterm_ends_the_node_from_every_state() {
    if reexec_in_netns("sigterm_ends_the_node_from_every_state") {
        return;
    }
    let d = scratch("sigterm");
    // A crack whose onset is 30 s away: the warmer runs 40 s ahead of the
    // start with 51.2 kHz sensors, seconds of work, in flight at the signal.
    std::fs::write(
        d.join("later.yaml"),
        "seed: 1\ntimeline:\n  - fault: { at_s: 30.0, name: c, kind: crack, gear: sun, tooth: 0, severity: 0.3 }\n",
    )
    .unwrap();
    std::fs::write(d.join("sc.yaml"), SCENARIO.replace("duration_s: 2.0\n", "")).unwrap();
    let cases: [(&str, &[&str]); 3] = [
        ("paused", &["--paused"]),
        (
            "rtf0",
            &[
                "--scenario",
                "sc.yaml",
                "--ros-args",
                "-p",
                "simulation.real_time_factor:=0.0",
            ],
        ),
        (
            "warm-up in flight",
            &[
                "--scenario",
                "later.yaml",
                "--ros-args",
                "-p",
                "simulation.vibration_sample_rate_hz:=51200.0",
            ],
        ),
    ];
    for (state, args) in cases {
        let bag = d.join(state.replace(' ', "_"));
        let mut child = common::bin()
            .current_dir(&d)
            .args(["run", "--quiet", "--record"])
            .arg(&bag)
            .args(args)
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        let _kill = KillOnPanic(child.id());
        // The bag's first file exists once the recorder has started.
        let started = Instant::now();
        let first = bag.join(format!("{}_0.mcap", bag.file_name().unwrap().to_str().unwrap()));
        while !first.exists() {
            assert!(started.elapsed() < Duration::from_secs(60), "{state}: never started");
            if let Some(s) = child.try_wait().unwrap() {
                panic!("{state}: exited before the signal: {s:?}: {}", stderr_of(&mut child));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(1500));
        let signalled = Instant::now();
        unsafe {
            libc_kill(child.id() as i32, 15);
        }
        // The node's own bound is 2 s (`node::STOP_BOUND`, past which it
        // exits 1); five times that here, so a loaded machine does not fail
        // it, while a hang (forever) does.
        let status = wait_at_most(&mut child, 10, state);
        let took = signalled.elapsed();
        let err = stderr_of(&mut child);
        eprintln!("{state}: ended {:.3} s after SIGTERM", took.as_secs_f64());
        assert!(status.success(), "{state}: {status:?}: {err}");
        assert!(err.contains("stopped by SIGINT/SIGTERM"), "{state}: {err}");
        let info = gearbox_sim::record::info(&bag).unwrap();
        assert!(info.is_complete(), "{state}: bag not finalised: {info:?}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

unsafe extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

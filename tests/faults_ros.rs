//! Issue 12, the ROS side of faults without DDS: an `inject_fault` request
//! becomes the model's fault or a refusal with its reason; the service's
//! name and onset rules; the faults and tooth-contact messages; and
//! `simulate --output` recording the faults topic with transient-local QoS.

mod common;
use gearbox_sim::model::{Fault, FaultKind, GearRef, MeshRef};
use gearbox_sim::msgdef;
use gearbox_sim::ros::faults::{self, FaultMsg, FaultRequestError, FaultState, MeshTeethMsg, ToothContactsMsg};
use gearbox_sim::ros::wire::TickMessages;
use gearbox_sim::sim::{NoHandler, Simulation};
use gearbox_sim::telemetry::Sample;

fn request(kind: &str) -> FaultMsg {
    FaultMsg {
        kind: kind.into(),
        ..Default::default()
    }
}

fn crack(gear: &str, planet: u32, tooth: u32, severity: f64) -> FaultMsg {
    FaultMsg {
        gear: gear.into(),
        planet,
        tooth,
        severity,
        ..request("crack")
    }
}

#[test]
fn every_kind_converts_and_round_trips() {
    let params = common::config_with(&[]).model;
    let cases = [
        (
            FaultMsg {
                name: "c".into(),
                onset_s: 2.0,
                ..crack("planet", 2, 25, 0.3)
            },
            FaultKind::Crack {
                gear: GearRef::Planet(2),
                tooth: 25,
            },
        ),
        (
            FaultMsg {
                depth_m: 20e-6,
                length_fraction: 0.5,
                ..FaultMsg {
                    kind: "spall".into(),
                    ..crack("ring", 0, 67, 0.1)
                }
            },
            FaultKind::Spall {
                gear: GearRef::Ring,
                tooth: 67,
                depth_m: 20e-6,
                length_fraction: 0.5,
            },
        ),
        (
            FaultMsg {
                planet: 1,
                clearance_m: 50e-6,
                severity: 0.4,
                ..request("planet_bearing_wear")
            },
            FaultKind::PlanetBearingWear {
                planet: 1,
                clearance_m: 50e-6,
            },
        ),
        (
            FaultMsg {
                clearance_m: 1e-4,
                ..request("carrier_ring_clearance")
            },
            FaultKind::CarrierRingClearance { clearance_m: 1e-4 },
        ),
        (
            FaultMsg {
                planet: 2,
                tangential_m: -30e-6,
                radial_m: 10e-6,
                ..request("pin_error")
            },
            FaultKind::PinError {
                planet: 2,
                tangential_m: -30e-6,
                radial_m: 10e-6,
            },
        ),
        (
            FaultMsg {
                mesh: "ring".into(),
                planet: 1,
                gap_m: 2e-4,
                ..request("radial_gap")
            },
            FaultKind::RadialGap {
                mesh: MeshRef::Ring(1),
                gap_m: 2e-4,
            },
        ),
    ];
    for (msg, kind) in cases {
        let f = msg.to_model(&params, 0.5).unwrap_or_else(|e| panic!("{msg:?}: {e}"));
        assert_eq!(f.kind, kind);
        assert_eq!(f.severity, msg.severity);
        // Onset: as asked when later than now, else now.
        assert_eq!(f.onset_secs, msg.onset_s.max(0.5));
        // Back to the message: what was asked for (onset resolved).
        let named = Fault {
            name: "x".into(),
            ..f.clone()
        };
        assert_eq!(
            FaultMsg::from_model(&named),
            FaultMsg {
                name: "x".into(),
                onset_s: f.onset_secs,
                ..msg.clone()
            }
        );
    }
}

#[test]
fn bad_requests_are_refused_with_the_reason() {
    let params = common::config_with(&[]).model;
    let refuse = |m: FaultMsg, words: &[&str]| {
        let e = m.to_model(&params, 0.0).expect_err(&format!("{m:?} accepted"));
        let text = e.to_string();
        for w in words {
            assert!(text.contains(w), "{m:?}: {text:?} lacks {w:?}");
        }
        e
    };
    refuse(crack("sun", 0, 99, 0.3), &["tooth 99", "sun", "16 teeth"]);
    refuse(crack("planet", 0, 26, 0.3), &["tooth 26", "26 teeth"]);
    refuse(crack("planet", 3, 1, 0.3), &["planet 3", "3"]);
    refuse(crack("sun", 0, 3, 1.0), &["severity 1", "[0, 1)"]);
    refuse(crack("sun", 0, 3, -0.1), &["severity -0.1"]);
    let nan = refuse(crack("sun", 0, 3, f64::NAN), &["severity", "NaN"]);
    assert!(matches!(nan, FaultRequestError::NotFinite { field: "severity", .. }));
    refuse(
        FaultMsg {
            onset_s: f64::INFINITY,
            ..crack("sun", 0, 3, 0.3)
        },
        &["onset_s", "inf"],
    );
    refuse(
        FaultMsg {
            clearance_m: -1e-4,
            ..request("carrier_ring_clearance")
        },
        &["clearance_m", ">= 0"],
    );
    refuse(
        FaultMsg {
            clearance_m: -1e-5,
            ..request("planet_bearing_wear")
        },
        &["clearance_m", ">= 0"],
    );
    refuse(
        FaultMsg {
            mesh: "sun".into(),
            gap_m: -1e-5,
            ..request("radial_gap")
        },
        &["gap_m", ">= 0"],
    );
    refuse(request("dent"), &["unknown kind `dent`", "crack"]);
    refuse(request(""), &["unknown kind ``"]);
    refuse(
        crack("carrier", 0, 3, 0.3),
        &["unknown gear `carrier`", "sun, planet or ring"],
    );
    refuse(
        FaultMsg {
            mesh: "planet".into(),
            ..request("radial_gap")
        },
        &["unknown mesh `planet`"],
    );
    // A field of another kind is a mistake, not something to ignore.
    refuse(
        FaultMsg {
            gap_m: 1e-4,
            ..crack("sun", 0, 3, 0.3)
        },
        &["gap_m", "does not apply"],
    );
    refuse(crack("sun", 1, 3, 0.3), &["planet", "does not apply"]);
    refuse(
        FaultMsg {
            tooth: 4,
            clearance_m: 1e-4,
            ..request("carrier_ring_clearance")
        },
        &["tooth", "does not apply"],
    );
    refuse(
        FaultMsg {
            depth_m: 1e-5,
            length_fraction: 0.0,
            kind: "spall".into(),
            ..crack("sun", 0, 3, 0.3)
        },
        &["length_fraction"],
    );
}

#[test]
fn injection_names_and_onsets_and_clearing() {
    let params = common::config_with(&[]).model;
    let now = 1.25;
    let f = crack("sun", 0, 3, 0.3).to_model(&params, now).unwrap();
    assert_eq!(f.onset_secs, now, "an onset before now means now");
    let (all, added) = faults::with_injected(&[], f.clone(), 1.5).unwrap();
    // The physics thread's time wins when it has moved on.
    assert_eq!((added.name.as_str(), added.onset_secs), ("crack_1", 1.5));
    let (all, second) = faults::with_injected(&all, f.clone(), 1.5).unwrap();
    assert_eq!(second.name, "crack_2");
    let later = FaultMsg {
        name: "mine".into(),
        onset_s: 9.0,
        ..crack("ring", 0, 5, 0.2)
    }
    .to_model(&params, now)
    .unwrap();
    let (all, mine) = faults::with_injected(&all, later.clone(), 1.5).unwrap();
    assert_eq!((mine.name.as_str(), mine.onset_secs), ("mine", 9.0));
    let dup = faults::with_injected(&all, later, 1.5).unwrap_err();
    assert!(dup.contains("`mine` is already"), "{dup}");
    assert_eq!(all.len(), 3);
    // Clearing: by name, an unknown name refuses the whole request, none = all.
    let (rest, gone) = faults::without(&all, &["crack_1".into()]).unwrap();
    assert_eq!(gone, ["crack_1"]);
    assert_eq!(
        rest.iter().map(|f| f.name.as_str()).collect::<Vec<_>>(),
        ["crack_2", "mine"]
    );
    let e = faults::without(&rest, &["crack_2".into(), "nope".into()]).unwrap_err();
    assert!(e.contains("`nope`") && e.contains("crack_2, mine"), "{e}");
    let (rest, gone) = faults::without(&rest, &[]).unwrap();
    assert!(rest.is_empty());
    assert_eq!(gone, ["crack_2", "mine"]);
    // The faults message carries the whole set.
    let m = FaultState::of(1.5, &all);
    assert_eq!(m.header.stamp.as_nanos(), 1_500_000_000);
    assert_eq!(m.faults.len(), 3);
    assert_eq!(m.faults[2].name, "mine");
    assert_eq!(m.faults[2].gear, "ring");
}

#[test]
fn an_injected_crack_changes_the_forces_only_from_its_tooth_s_contact() {
    // What the physics thread does with an accepted request, on a Simulation.
    let cfg = common::config_with(&["gravity_enabled:=false"]);
    let mut healthy = Simulation::new(&cfg).unwrap();
    let mut faulty = Simulation::new(&cfg).unwrap();
    let f = crack("sun", 0, 3, 0.5).to_model(&cfg.model, 0.0).unwrap();
    let (all, _) = faults::with_injected(faulty.model().faults(), f, faulty.t_secs()).unwrap();
    faulty.set_faults(&all).unwrap();
    let (mut a, mut b) = (Sample::for_model(healthy.model()), Sample::for_model(faulty.model()));
    let mut first = None;
    for k in 1..=300 {
        healthy.advance_tick(&mut NoHandler).unwrap();
        faulty.advance_tick(&mut NoHandler).unwrap();
        healthy.fill_sample(&mut a);
        faulty.fill_sample(&mut b);
        assert_eq!(a.tooth_contacts, b.tooth_contacts, "kinematics do not depend on faults");
        let differ = a.meshes.iter().zip(&b.meshes).any(|(x, y)| x.drive_n != y.drive_n);
        let sun3 = (0..3).any(|j| b.tooth_contacts[2 * j].has_central_tooth(3));
        if differ && first.is_none() {
            first = Some(k);
            assert!(sun3, "tick {k}: forces differ while sun tooth 3 is not in contact");
        }
        if first.is_none() {
            assert!(!sun3 || k == 1, "tick {k}: sun tooth 3 in contact, yet nothing changed");
        }
    }
    assert!(first.is_some(), "the crack changed nothing in 300 ms");
}

#[test]
fn tooth_contact_messages_carry_the_kinematics() {
    let cfg = common::config_with(&[]);
    let mut sim = Simulation::new(&cfg).unwrap();
    let mut msgs = TickMessages::new(vec![]);
    let mut s = Sample::for_model(sim.model());
    for _ in 0..37 {
        sim.advance_tick(&mut NoHandler).unwrap();
    }
    sim.fill_sample(&mut s);
    msgs.fill(&s, "gearbox_carrier");
    let m = &msgs.tooth_contacts;
    assert_eq!(m.header.stamp.as_nanos(), 37_000_000);
    assert_eq!(m.meshes.len(), 6);
    for (e, mesh) in m.meshes.iter().enumerate() {
        let truth = sim.model().teeth_in_contact(e, s.t_secs);
        assert_eq!(mesh.mesh, (e % 2) as u8);
        assert_eq!(mesh.planet, (e / 2) as u32);
        let pairs: Vec<(u32, u32)> = truth
            .as_slice()
            .iter()
            .map(|p| (p.central_tooth as u32, p.planet_tooth as u32))
            .collect();
        let got: Vec<(u32, u32)> = mesh
            .gear_tooth
            .iter()
            .copied()
            .zip(mesh.planet_tooth.iter().copied())
            .collect();
        assert_eq!(got, pairs, "mesh {e}");
        assert!((1..=2).contains(&got.len()));
    }
    // The constants match the definition.
    let def = msgdef::lookup("gearbox_msgs/MeshTeeth").unwrap();
    let c = |n: &str| {
        def.constants
            .iter()
            .find(|c| c.name == n)
            .unwrap()
            .value
            .parse::<u8>()
            .unwrap()
    };
    assert_eq!(
        (c("SUN_PLANET"), c("RING_PLANET")),
        (MeshTeethMsg::SUN_PLANET, MeshTeethMsg::RING_PLANET)
    );
    let _ = ToothContactsMsg::default();
}

#[test]
fn simulate_output_records_the_faults_latched_and_the_tooth_contacts() {
    let dir = std::env::temp_dir().join(format!("gearbox-faults-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let params = std::env::temp_dir().join(format!("gearbox-faults-sim-{}.yaml", std::process::id()));
    std::fs::write(
        &params,
        "/**:\n  ros__parameters:\n    faults:\n      worn:\n        kind: planet_bearing_wear\n        planet: 1\n        clearance_mm: 0.05\n        severity: 0.3\n        onset_s: 0.02\n",
    )
    .unwrap();
    let out = common::bin()
        .args(["simulate", "--duration", "0.05", "--output"])
        .arg(&dir)
        .args(["--ros-args", "--params-file"])
        .arg(&params)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap()).unwrap();
    let topics = meta["rosbag2_bagfile_information"]["topics_with_message_count"]
        .as_sequence()
        .unwrap();
    let topic = |name: &str| {
        topics
            .iter()
            .find(|t| t["topic_metadata"]["name"].as_str() == Some(name))
            .unwrap_or_else(|| panic!("{name} not in the bag"))
    };
    let f = topic("/gearbox/faults");
    assert_eq!(f["message_count"].as_u64(), Some(1));
    let qos: serde_yaml_ng::Value =
        serde_yaml_ng::from_str(f["topic_metadata"]["offered_qos_profiles"].as_str().unwrap()).unwrap();
    assert_eq!(
        (
            qos[0]["durability"].as_u64(),
            qos[0]["reliability"].as_u64(),
            qos[0]["depth"].as_u64()
        ),
        (Some(1), Some(1), Some(1)),
        "transient local, reliable, keep last 1: {qos:?}"
    );
    assert_eq!(topic("/gearbox/tooth_contacts")["message_count"].as_u64(), Some(50));
    // The message itself, decoded from the file.
    let file = gearbox_sim::record::bag_files(&dir).unwrap().remove(0);
    let buf = std::fs::read(file).unwrap();
    let mut found = Vec::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/gearbox/faults" {
            found.push((
                m.log_time,
                gearbox_sim::record::decode_cdr::<FaultState>(&m.data).unwrap(),
            ));
        }
    }
    assert_eq!(found.len(), 1);
    let (t, msg) = &found[0];
    assert_eq!(*t, 0, "the configured faults are recorded at the start");
    assert_eq!(msg.faults.len(), 1);
    let w = &msg.faults[0];
    assert_eq!(
        (w.name.as_str(), w.kind.as_str(), w.planet),
        ("worn", "planet_bearing_wear", 1)
    );
    assert_eq!((w.clearance_m, w.severity, w.onset_s), (5.0e-5, 0.3, 0.02));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&params);
}

//! Malformed CDR payloads never crash the decoders (issue 31): every topic
//! the node subscribes to (`carrier_torque`, `aero_load`), every service
//! request it serves (`inject_fault`, `clear_faults`, the world-control
//! triggers, `get_type_description`, and the parameter services the
//! ros2-client layer decodes for it) through the decoder the node's readers
//! use, and every recorded type through the bag readers' `decode_cdr`.
//! Payloads: valid encodings with bit flips, truncations, length words set
//! to extremes, and random words biased to small counts. A payload that
//! decodes must re-encode to a payload that decodes to the same bytes again
//! (nothing half-read); a payload claiming more elements than it holds is
//! an error, not an allocation.
//!
//! `GEARBOX_FUZZ_CASES` (default 2000) sets the cases per type;
//! `GEARBOX_FUZZ_SEED` the first seed.

use gearbox_sim::record::decode_cdr;
use gearbox_sim::ros::faults::{
    ClearFaultsRequest, FaultMsg, FaultState, InjectFaultRequest, MeshTeethMsg, ToothContactsMsg,
};
use gearbox_sim::ros::wire::{
    self, Accelerometers, BearingLoads, Float64, GearboxState, GetTypeDescriptionRequest, MeshStates, Message, Tacho,
    ToothForces, TriggerRequest, Vector3, Vibration, Wrench,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use ros2_client::dds::rustdds::no_key::{Decode, DefaultDecoder};
use ros2_client::dds::rustdds::{CDRDeserializerAdapter, RepresentationIdentifier};
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, GetParameterTypesRequest, GetParametersRequest, ListParametersRequest,
    SetParametersRequest,
};
use serde::{de::DeserializeOwned, Serialize};
use std::panic::{catch_unwind, AssertUnwindSafe};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The node's decoder: what a `Subscription`/`Server` of ros2-client runs
/// on a sample's payload (after its 4-byte representation header).
fn node_decode<T: DeserializeOwned + 'static>(payload: &[u8]) -> Result<T, String> {
    if payload.len() < 4 {
        return Err("no representation header".into());
    }
    let rep = RepresentationIdentifier::from_bytes(&payload[..2]).map_err(|e| e.to_string())?;
    <CDRDeserializerAdapter<T> as DefaultDecoder<T>>::DECODER
        .decode_bytes(&payload[4..], rep)
        .map_err(|e| e.to_string())
}

/// One damaged or random payload from the valid `bases`.
fn payload(bases: &[Vec<u8>], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut b = bases[rng.random_range(0..bases.len())].clone();
    match rng.random_range(0..5) {
        0 => {
            for _ in 0..rng.random_range(1..=4) {
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
            }
        }
        1 => b.truncate(rng.random_range(0..b.len())),
        2 => {
            // A 4-aligned word (a length or count) set to an extreme.
            let words = (b.len().saturating_sub(4)) / 4;
            if words > 0 {
                let at = 4 + 4 * rng.random_range(0..words);
                let v: u32 = [u32::MAX, 0x8000_0000, 0x4000_0001, 65_536, 0, 1, rng.random()][rng.random_range(0..7)];
                b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
        3 => {
            // Random words, mostly small counts, after a valid header.
            let n = rng.random_range(0..64);
            b.truncate(4);
            for _ in 0..n {
                let w: u32 = if rng.random_bool(0.7) {
                    rng.random_range(0..4)
                } else {
                    rng.random()
                };
                b.extend_from_slice(&w.to_le_bytes());
            }
        }
        _ => {
            let extra = rng.random_range(1..16);
            b.extend((0..extra).map(|_| rng.random::<u8>()));
        }
    }
    b
}

/// `cases` payloads decoded as `T` by `decode`; returns the panics.
fn fuzz<T: Serialize + DeserializeOwned + 'static>(
    name: &str,
    bases: Vec<Vec<u8>>,
    decode: fn(&[u8]) -> Result<T, String>,
    seed: u64,
    cases: u64,
) -> (Vec<String>, u64) {
    let mut crashes = Vec::new();
    let mut decoded = 0;
    for b in &bases {
        assert!(decode(b).is_ok(), "{name}: a valid base payload does not decode");
    }
    for i in 0..cases {
        let mut rng = ChaCha8Rng::seed_from_u64(seed + i);
        let p = payload(&bases, &mut rng);
        let r = catch_unwind(AssertUnwindSafe(|| {
            if let Ok(v) = decode(&p) {
                // What decoded is a whole value: its encoding reads back as itself.
                let again = wire::to_cdr(&v).expect("re-encodes");
                let w = decode(&again).expect("its own encoding decodes");
                assert_eq!(wire::to_cdr(&w).unwrap(), again, "re-decoded value differs");
                return true;
            }
            false
        }));
        match r {
            Ok(ok) => decoded += ok as u64,
            Err(e) => crashes.push(format!(
                "{name} seed {}: {:?}: {}",
                seed + i,
                p,
                e.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            )),
        }
    }
    (crashes, decoded)
}

fn enc<T: Serialize>(v: &T) -> Vec<u8> {
    wire::to_cdr(v).unwrap()
}

fn ex<T: Message + Serialize>() -> Vec<u8> {
    enc(&T::example())
}

/// A populated fault, every string and number set.
fn fault() -> FaultMsg {
    FaultMsg {
        name: "crack_1".into(),
        kind: "crack".into(),
        gear: "sun".into(),
        mesh: "sun_planet".into(),
        planet: 1,
        tooth: 3,
        severity: 0.4,
        onset_s: 0.5,
        depth_m: 1e-3,
        length_fraction: 0.5,
        ..Default::default()
    }
}

/// Minimal valid encodings of the parameter-service requests, written out:
/// the ros2-client types have no constructor for a populated value.
fn strings_request(names: &[&str]) -> Vec<u8> {
    let mut b = vec![0, 1, 0, 0];
    b.extend((names.len() as u32).to_le_bytes());
    for n in names {
        while (b.len() - 4) % 4 != 0 {
            b.push(0);
        }
        b.extend((n.len() as u32 + 1).to_le_bytes());
        b.extend(n.as_bytes());
        b.push(0);
    }
    b
}

macro_rules! both {
    ($crashes:ident, $decoded:ident, $seed:expr, $cases:expr, $t:ty, $bases:expr) => {{
        let (c, d) = fuzz::<$t>(
            concat!("node ", stringify!($t)),
            $bases,
            node_decode::<$t>,
            $seed,
            $cases,
        );
        $crashes.extend(c);
        $decoded += d;
    }};
}

macro_rules! bag {
    ($crashes:ident, $decoded:ident, $seed:expr, $cases:expr, $t:ty, $bases:expr) => {{
        let (c, d) = fuzz::<$t>(
            concat!("bag ", stringify!($t)),
            $bases,
            |p| decode_cdr::<$t>(p).map_err(|e| e.to_string()),
            $seed,
            $cases,
        );
        $crashes.extend(c);
        $decoded += d;
    }};
}

#[test]
fn malformed_payloads_do_not_crash_the_decoders() {
    let cases = env_u64("GEARBOX_FUZZ_CASES", 2000);
    let seed = env_u64("GEARBOX_FUZZ_SEED", 31);
    let mut crashes = Vec::new();
    let mut decoded = 0u64;
    let mut types = 0;
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    // What the node decodes: subscriptions and service requests.
    let wrench = Wrench {
        force: Vector3 {
            x: 1.0,
            y: -2.0,
            z: 3.0,
        },
        torque: Vector3 {
            x: 4.0,
            y: 5.0,
            z: -6.0,
        },
    };
    both!(
        crashes,
        decoded,
        seed,
        cases,
        Float64,
        vec![enc(&Float64 { data: 2.5e5 })]
    );
    both!(crashes, decoded, seed, cases, Wrench, vec![enc(&wrench)]);
    both!(
        crashes,
        decoded,
        seed,
        cases,
        InjectFaultRequest,
        vec![enc(&InjectFaultRequest { fault: fault() })]
    );
    both!(
        crashes,
        decoded,
        seed,
        cases,
        ClearFaultsRequest,
        vec![
            enc(&ClearFaultsRequest {
                names: vec!["crack_1".into(), "pit".into()]
            }),
            enc(&ClearFaultsRequest::default())
        ]
    );
    both!(
        crashes,
        decoded,
        seed,
        cases,
        TriggerRequest,
        vec![enc(&TriggerRequest::default())]
    );
    both!(
        crashes,
        decoded,
        seed,
        cases,
        GetTypeDescriptionRequest,
        vec![enc(&GetTypeDescriptionRequest {
            type_name: "gearbox_msgs/msg/ToothForces".into(),
            type_hash: "RIHS01_00".into(),
            include_type_sources: true,
        })]
    );
    let names = strings_request(&["model.carrier_torque_n_m", "simulation.real_time_factor"]);
    both!(crashes, decoded, seed, cases, GetParametersRequest, vec![names.clone()]);
    both!(
        crashes,
        decoded,
        seed,
        cases,
        GetParameterTypesRequest,
        vec![names.clone()]
    );
    both!(
        crashes,
        decoded,
        seed,
        cases,
        DescribeParametersRequest,
        vec![names.clone()]
    );
    let mut list = names.clone();
    list.extend([0, 0, 0, 0]);
    list.extend(1u64.to_le_bytes());
    both!(crashes, decoded, seed, cases, ListParametersRequest, vec![list]);
    // Zero parameters: the random-word and extreme-count cases fill in the rest.
    both!(
        crashes,
        decoded,
        seed,
        cases,
        SetParametersRequest,
        vec![vec![0, 1, 0, 0, 0, 0, 0, 0]]
    );
    types += 11;
    // What the bag readers decode.
    let teeth = ToothContactsMsg {
        meshes: vec![MeshTeethMsg {
            mesh: 1,
            planet: 2,
            gear_tooth: vec![3, 4],
            planet_tooth: vec![5],
        }],
        ..ToothContactsMsg::example()
    };
    let faults = FaultState {
        faults: vec![fault(), fault()],
        ..Default::default()
    };
    bag!(crashes, decoded, seed, cases, ToothForces, vec![ex::<ToothForces>()]);
    bag!(crashes, decoded, seed, cases, BearingLoads, vec![ex::<BearingLoads>()]);
    bag!(crashes, decoded, seed, cases, MeshStates, vec![ex::<MeshStates>()]);
    bag!(crashes, decoded, seed, cases, GearboxState, vec![ex::<GearboxState>()]);
    bag!(crashes, decoded, seed, cases, Vibration, vec![ex::<Vibration>()]);
    bag!(
        crashes,
        decoded,
        seed,
        cases,
        Accelerometers,
        vec![ex::<Accelerometers>()]
    );
    bag!(crashes, decoded, seed, cases, Tacho, vec![ex::<Tacho>()]);
    bag!(crashes, decoded, seed, cases, Float64, vec![ex::<Float64>()]);
    bag!(crashes, decoded, seed, cases, Wrench, vec![enc(&wrench)]);
    bag!(crashes, decoded, seed, cases, ToothContactsMsg, vec![enc(&teeth)]);
    bag!(crashes, decoded, seed, cases, FaultState, vec![enc(&faults)]);
    types += 11;
    std::panic::set_hook(hook);
    eprintln!(
        "{cases} payloads for each of {types} decoders (seeds {seed}..{}): {} crashes, {decoded} decoded whole",
        seed + cases,
        crashes.len()
    );
    assert!(crashes.is_empty(), "{} crashes:\n{}", crashes.len(), crashes.join("\n"));
}

/// A sequence that claims four billion elements in a few bytes is refused
/// by both decoders (the length is bounded by the payload).
#[test]
fn sequence_longer_than_its_payload_is_refused() {
    let mut p = vec![0, 1, 0, 0];
    p.extend(u32::MAX.to_le_bytes());
    p.extend([0u8; 8]);
    assert!(node_decode::<ClearFaultsRequest>(&p).is_err());
    assert!(decode_cdr::<ClearFaultsRequest>(&p).is_err());
}

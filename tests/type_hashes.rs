//! Issue 11 gap 2: the REP 2016 type descriptions and RIHS01 hashes the node
//! computes from msg/ (and its embedded standard definitions) equal what
//! rosidl generates: the colcon build of msg/ (`GEARBOX_ROS2_WS`) for
//! gearbox_msgs, the Jazzy wheels' `share/<pkg>/msg/<Type>.json` (in the
//! test venv) for the standard packages. Skipped only outside CI when the
//! references are missing; under `CI=true` a missing reference fails.

mod common;
use gearbox_sim::msgdef::{DEFINITIONS, SERVICES};
use gearbox_sim::ros::type_description::{self, TypeDescription};
use std::path::{Path, PathBuf};

/// `share/` of the test venv (the Python prefix), if it has the wheels' files.
fn venv_share() -> Option<PathBuf> {
    let out = std::process::Command::new(common::test_python())
        .args(["-c", "import sys; print(sys.prefix)"])
        .output()
        .ok()?;
    let share = Path::new(String::from_utf8_lossy(&out.stdout).trim()).join("share");
    share.join("std_msgs/msg/Float64.json").exists().then_some(share)
}

/// Fields without `default_value`: rosidl writes IDL-normalised defaults,
/// and the hash leaves them out.
fn without_defaults(mut d: TypeDescription) -> TypeDescription {
    for f in d.type_description.fields.iter_mut().chain(
        d.referenced_type_descriptions
            .iter_mut()
            .flat_map(|r| r.fields.iter_mut()),
    ) {
        f.default_value.clear();
    }
    d
}

#[test]
fn type_hashes_equal_what_rosidl_generates() {
    // The share dirs of the colcon install: one when merged, one per package
    // (gearbox_msgs, the test-only tf2_msgs) in colcon's default layout.
    let ws_shares: Option<Vec<PathBuf>> = common::ros2_ws_if_built().map(|w| {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&w)
            .map(|d| d.filter_map(|e| Some(e.ok()?.path().join("share"))).collect())
            .unwrap_or_default();
        v.push(w.join("share"));
        v.retain(|p| p.is_dir());
        v
    });
    let venv = venv_share();
    let (ws_shares, venv) = match (ws_shares, venv) {
        (Some(w), Some(v)) if w.iter().any(|p| p.join("gearbox_msgs/msg").is_dir()) => (w, v),
        (w, v) => {
            let why = format!(
                "references missing: GEARBOX_ROS2_WS share {w:?} (needs gearbox_msgs/msg/*.json), test venv share {v:?} \
                 (needs the Jazzy message wheels); scripts/test provides both"
            );
            assert!(!common::under_ci(), "{why}");
            eprintln!("skipped: {why}");
            return;
        }
    };
    let mut checked = 0;
    let all = DEFINITIONS
        .iter()
        .map(|(n, _)| (*n, "msg"))
        .chain(SERVICES.iter().map(|(n, _)| (*n, "srv")));
    for (name, kind) in all {
        let (pkg, ty) = name.split_once('/').unwrap();
        let ros_name = format!("{pkg}/{kind}/{ty}");
        let rel = format!("{pkg}/{kind}/{ty}.json");
        let file = ws_shares
            .iter()
            .chain([&venv])
            .map(|s| s.join(&rel))
            .find(|p| p.exists())
            .unwrap_or_else(|| panic!("no rosidl reference {rel} in {ws_shares:?} or {venv:?}"));
        let text = std::fs::read_to_string(&file).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let reference: TypeDescription = serde_json::from_value(json["type_description_msg"].clone()).unwrap();
        let ours = match kind {
            "msg" => type_description::describe(name),
            _ => type_description::describe_service(name),
        }
        .unwrap();
        assert_eq!(
            without_defaults(ours.clone()),
            without_defaults(reference),
            "{ros_name}: description differs from {file:?}"
        );
        // Every hash in the file: the type's own and those of the types it references.
        for h in json["type_hashes"].as_array().unwrap() {
            let t = h["type_name"].as_str().unwrap();
            let ours = match t.split('/').nth(1) {
                Some("srv") if !t.ends_with("_Request") && !t.ends_with("_Response") && !t.ends_with("_Event") => {
                    type_description::service_type_hash(t)
                }
                Some("srv") => continue, // parts of a service: covered by its description above
                _ => type_description::type_hash(t),
            };
            assert_eq!(ours.unwrap(), h["hash_string"].as_str().unwrap(), "{t} (from {file:?})");
        }
        assert_eq!(json["type_hashes"][0]["type_name"], ros_name.as_str());
        checked += 1;
    }
    assert_eq!(checked, DEFINITIONS.len() + SERVICES.len());
    eprintln!("{checked} type hashes equal rosidl's");
}

//! rosbag2's `metadata.yaml` (BagMetadata version 8, ROS 2 Jazzy) and
//! the `offered_qos_profiles` YAML, written the way rosbag2's yaml-cpp
//! encoders lay them out (policies as rmw enum integers, as versions <= 8
//! store them; rosbag2 reads them back by that version).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// rosbag2 bag metadata version written.
pub const METADATA_VERSION: u32 = 8;
/// `ros_distro` written (the distribution whose format version 8 is).
pub const ROS_DISTRO: &str = "jazzy";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    KeepLast(u32),
    KeepAll,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    Reliable,
    BestEffort,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    Volatile,
    TransientLocal,
}

/// The QoS a topic is offered with (stored in the bag so `ros2 bag play`
/// republishes with it). Deadline, lifespan and lease are infinite,
/// liveliness automatic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub history: History,
    pub reliability: Reliability,
    pub durability: Durability,
}

impl Qos {
    /// Reliable, volatile, keep last 10 (rclcpp's default for publishers).
    pub const DEFAULT: Qos = Qos {
        history: History::KeepLast(10),
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
    };
    /// tf2_ros's `DynamicBroadcasterQoS` (`/tf`): reliable, volatile, keep last 100.
    pub const TF: Qos = Qos {
        history: History::KeepLast(100),
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
    };
    /// Latched state (the faults topic): reliable, transient local, keep
    /// last 1, so a late subscriber, and `ros2 bag play`'s, gets the last message.
    pub const LATCHED: Qos = Qos {
        history: History::KeepLast(1),
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
    };
    /// rclcpp's `ClockQoS`: best effort, keep last 1.
    pub const CLOCK: Qos = Qos {
        history: History::KeepLast(1),
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
    };

    /// One-element `offered_qos_profiles` YAML sequence, as rosbag2's
    /// `serialize_rclcpp_qos_vector` dumps it (no trailing newline).
    pub fn profiles_yaml(&self) -> String {
        let (history, depth) = match self.history {
            History::KeepLast(d) => (1, d),
            History::KeepAll => (2, 0),
        };
        let reliability = match self.reliability {
            Reliability::Reliable => 1,
            Reliability::BestEffort => 2,
        };
        let durability = match self.durability {
            Durability::TransientLocal => 1,
            Durability::Volatile => 2,
        };
        // RMW_DURATION_INFINITE as rmw_time_t.
        let inf = "\n    sec: 9223372036\n    nsec: 854775807";
        format!(
            "- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  durability: {durability}\n  deadline:{inf}\n  lifespan:{inf}\n  liveliness: 1\n  liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false"
        )
    }
}

/// One topic of the bag.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicEntry {
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// `offered_qos_profiles` YAML ([`Qos::profiles_yaml`]).
    pub offered_qos_profiles: String,
    pub message_count: u64,
}

/// One file of the bag.
#[derive(Debug, Clone, PartialEq)]
pub struct FileEntry {
    /// Relative to the bag directory.
    pub path: String,
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
}

/// The REP 2016 hash of `type_name` (rosbag2's `type_description_hash`;
/// empty for a type without a definition here, as rosbag2 writes it then).
pub fn type_hash(type_name: &str) -> String {
    crate::ros::type_description::type_hash(type_name).unwrap_or_default()
}

/// What `metadata.yaml` says.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BagMetadata {
    pub topics: Vec<TopicEntry>,
    pub files: Vec<FileEntry>,
    pub custom_data: BTreeMap<String, String>,
}

impl BagMetadata {
    pub fn message_count(&self) -> u64 {
        self.files.iter().map(|f| f.message_count).sum()
    }

    /// (start, end) over the files that hold messages; (0, 0) if none.
    pub fn bounds_ns(&self) -> (u64, u64) {
        let mut it = self.files.iter().filter(|f| f.message_count > 0);
        let Some(first) = it.next() else { return (0, 0) };
        let (mut start, mut end) = (first.starting_time_ns, first.starting_time_ns + first.duration_ns);
        for f in it {
            start = start.min(f.starting_time_ns);
            end = end.max(f.starting_time_ns + f.duration_ns);
        }
        (start, end)
    }

    /// The BagMetadata mapping at indentation `ind` (what follows
    /// `rosbag2_bagfile_information:` in metadata.yaml, and the
    /// `serialized_metadata` of the `rosbag2` MCAP metadata record).
    pub fn yaml_body(&self, ind: &str) -> String {
        let (start, end) = self.bounds_ns();
        let q = |s: &str| serde_json::to_string(s).expect("string to JSON"); // a JSON string is a YAML double-quoted scalar
        let mut o = String::new();
        let _ = writeln!(o, "{ind}version: {METADATA_VERSION}");
        let _ = writeln!(o, "{ind}storage_identifier: mcap");
        let _ = writeln!(o, "{ind}duration:\n{ind}  nanoseconds: {}", end - start);
        let _ = writeln!(o, "{ind}starting_time:\n{ind}  nanoseconds_since_epoch: {start}");
        let _ = writeln!(o, "{ind}message_count: {}", self.message_count());
        let _ = writeln!(o, "{ind}topics_with_message_count:");
        for t in &self.topics {
            let _ = writeln!(o, "{ind}  - topic_metadata:");
            let _ = writeln!(o, "{ind}      name: {}", t.name);
            let _ = writeln!(o, "{ind}      type: {}", t.type_name);
            let _ = writeln!(o, "{ind}      serialization_format: cdr");
            let _ = writeln!(o, "{ind}      offered_qos_profiles: {}", q(&t.offered_qos_profiles));
            let _ = writeln!(o, "{ind}      type_description_hash: {}", q(&type_hash(&t.type_name)));
            let _ = writeln!(o, "{ind}    message_count: {}", t.message_count);
        }
        if self.topics.is_empty() {
            o.truncate(o.len() - 1);
            o.push_str(" []\n");
        }
        let _ = writeln!(o, "{ind}compression_format: \"\"");
        let _ = writeln!(o, "{ind}compression_mode: \"\"");
        let _ = writeln!(o, "{ind}relative_file_paths:");
        for f in &self.files {
            let _ = writeln!(o, "{ind}  - {}", f.path);
        }
        let _ = writeln!(o, "{ind}files:");
        for f in &self.files {
            let _ = writeln!(o, "{ind}  - path: {}", f.path);
            let _ = writeln!(
                o,
                "{ind}    starting_time:\n{ind}      nanoseconds_since_epoch: {}",
                f.starting_time_ns
            );
            let _ = writeln!(o, "{ind}    duration:\n{ind}      nanoseconds: {}", f.duration_ns);
            let _ = writeln!(o, "{ind}    message_count: {}", f.message_count);
        }
        if self.custom_data.is_empty() {
            let _ = writeln!(o, "{ind}custom_data: ~");
        } else {
            let _ = writeln!(o, "{ind}custom_data:");
            for (k, v) in &self.custom_data {
                let _ = writeln!(o, "{ind}  {}: {}", k, q(v));
            }
        }
        let _ = writeln!(o, "{ind}ros_distro: {ROS_DISTRO}");
        o
    }

    /// The whole `metadata.yaml`.
    pub fn to_yaml(&self) -> String {
        format!("rosbag2_bagfile_information:\n{}", self.yaml_body("  "))
    }
}

/// Writes `path` via a temporary file, an fsync and a rename, so a crash
/// leaves the old or the new content; the temporary file never stays behind.
pub(crate) fn write_atomically(path: &Path, data: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let r = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(data)?;
        f.sync_data()?;
        std::fs::rename(&tmp, path)
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_yaml_parses_back_with_the_expected_fields() {
        let mut m = BagMetadata::default();
        m.topics.push(TopicEntry {
            name: "/clock".into(),
            type_name: "rosgraph_msgs/msg/Clock".into(),
            offered_qos_profiles: Qos::CLOCK.profiles_yaml(),
            message_count: 3,
        });
        m.files.push(FileEntry {
            path: "b_0.mcap".into(),
            starting_time_ns: 1_000_000,
            duration_ns: 2_000_000,
            message_count: 3,
        });
        m.custom_data
            .insert("gearbox_sim.config_json".into(), "{\"a\": \"x\\ny\"}".into());
        let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&m.to_yaml()).unwrap();
        let b = &v["rosbag2_bagfile_information"];
        assert_eq!(b["version"].as_u64(), Some(8));
        assert_eq!(b["duration"]["nanoseconds"].as_u64(), Some(2_000_000));
        assert_eq!(b["starting_time"]["nanoseconds_since_epoch"].as_u64(), Some(1_000_000));
        let t = &b["topics_with_message_count"][0];
        assert_eq!(t["message_count"].as_u64(), Some(3));
        assert_eq!(
            t["topic_metadata"]["type_description_hash"].as_str(),
            Some("RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564")
        );
        let qos: serde_yaml_ng::Value =
            serde_yaml_ng::from_str(t["topic_metadata"]["offered_qos_profiles"].as_str().unwrap()).unwrap();
        assert_eq!(qos[0]["reliability"].as_u64(), Some(2));
        assert_eq!(qos[0]["deadline"]["sec"].as_u64(), Some(9223372036));
        assert_eq!(
            b["custom_data"]["gearbox_sim.config_json"].as_str(),
            Some("{\"a\": \"x\\ny\"}")
        );
        assert_eq!(b["files"][0]["path"].as_str(), Some("b_0.mcap"));
        assert_eq!(b["relative_file_paths"][0].as_str(), Some("b_0.mcap"));
    }
}

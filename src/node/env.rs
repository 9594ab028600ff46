//! The ROS 2 environment variables that pick the DDS domain and discovery
//! range (ros2-client does not read them): `ROS_DOMAIN_ID`,
//! `ROS_AUTOMATIC_DISCOVERY_RANGE` and the older `ROS_LOCALHOST_ONLY`.

use super::NodeError;
use std::net::{IpAddr, Ipv4Addr};

/// Where discovery reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Multicast on every interface (ROS 2's default, `SUBNET`/`SYSTEM_DEFAULT`).
    Subnet,
    /// Loopback only (`LOCALHOST`, or `ROS_LOCALHOST_ONLY=1`).
    Localhost,
    /// No discovery beyond this process (`OFF`): no interface is used.
    Off,
}

/// The DDS settings taken from the environment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DdsEnvironment {
    pub domain_id: u16,
    pub range: DiscoveryRange,
}

impl DdsEnvironment {
    /// Reads the process environment.
    pub fn from_env() -> Result<Self, NodeError> {
        Self::from_vars(|k| std::env::var(k).ok())
    }

    /// Reads through `get` (testable without touching the environment).
    pub fn from_vars(get: impl Fn(&str) -> Option<String>) -> Result<Self, NodeError> {
        let domain_id = match get("ROS_DOMAIN_ID")
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
        {
            None => 0,
            Some(s) => match s.parse::<u16>() {
                // DDS allows 0..=232 with the default port mapping.
                Ok(d) if d <= 232 => d,
                _ => {
                    return Err(NodeError::Environment(format!(
                        "ROS_DOMAIN_ID = {s:?}: must be an integer in [0, 232]"
                    )))
                }
            },
        };
        let localhost_only = match get("ROS_LOCALHOST_ONLY").as_deref().map(str::trim) {
            None | Some("") | Some("0") => false,
            Some("1") => true,
            Some(other) => {
                return Err(NodeError::Environment(format!(
                    "ROS_LOCALHOST_ONLY = {other:?}: must be 0 or 1"
                )))
            }
        };
        let range = match get("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref().map(str::trim) {
            None | Some("") | Some("SUBNET") | Some("SYSTEM_DEFAULT") => DiscoveryRange::Subnet,
            Some("LOCALHOST") => DiscoveryRange::Localhost,
            Some("OFF") => DiscoveryRange::Off,
            Some(other) => {
                return Err(NodeError::Environment(format!(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE = {other:?}: must be SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT"
                )))
            }
        };
        // As rmw does: the deprecated ROS_LOCALHOST_ONLY=1 narrows to loopback.
        let range = if localhost_only {
            DiscoveryRange::Localhost
        } else {
            range
        };
        Ok(DdsEnvironment { domain_id, range })
    }

    /// A RustDDS participant for these settings.
    pub fn participant(&self) -> Result<ros2_client::dds::rustdds::DomainParticipant, NodeError> {
        let mut b = ros2_client::dds::rustdds::DomainParticipantBuilder::new(self.domain_id);
        match self.range {
            DiscoveryRange::Subnet => {}
            DiscoveryRange::Localhost => b = b.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]),
            DiscoveryRange::Off => b = b.with_only_networks(Vec::<IpAddr>::new()).same_host_loopback(false),
        }
        b.build().map_err(|e| NodeError::Dds(format!("{e:?}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(vars: &[(&str, &str)]) -> Result<DdsEnvironment, NodeError> {
        let vars: Vec<(String, String)> = vars.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        DdsEnvironment::from_vars(|k| vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone()))
    }

    #[test]
    fn defaults_domain_and_ranges() {
        assert_eq!(
            env(&[]).unwrap(),
            DdsEnvironment {
                domain_id: 0,
                range: DiscoveryRange::Subnet
            }
        );
        assert_eq!(env(&[("ROS_DOMAIN_ID", "42")]).unwrap().domain_id, 42);
        assert_eq!(
            env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")]).unwrap().range,
            DiscoveryRange::Localhost
        );
        assert_eq!(
            env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")]).unwrap().range,
            DiscoveryRange::Off
        );
        assert_eq!(
            env(&[("ROS_LOCALHOST_ONLY", "1"), ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")])
                .unwrap()
                .range,
            DiscoveryRange::Localhost
        );
    }

    #[test]
    fn bad_values_name_the_variable() {
        for (k, v) in [
            ("ROS_DOMAIN_ID", "300"),
            ("ROS_DOMAIN_ID", "x"),
            ("ROS_LOCALHOST_ONLY", "yes"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LAN"),
        ] {
            let e = env(&[(k, v)]).unwrap_err().to_string();
            assert!(e.contains(k), "{e}");
        }
    }
}

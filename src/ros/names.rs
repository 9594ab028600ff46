//! ROS 2 name resolution and remapping, as rcl does it, shared by the
//! node's endpoints and the names its recording gives them.

/// The fully qualified name of `name`: a relative name is under
/// `namespace`, `~/...` under the node `node_fqn`, `/...` as it is.
pub fn resolve(name: &str, namespace: &str, node_fqn: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(private) = name.strip_prefix("~/") {
        format!("{}/{private}", node_fqn.trim_end_matches('/'))
    } else {
        format!("{}/{name}", namespace.trim_end_matches('/'))
    }
}

/// The fully qualified name of node `node` in `namespace`.
pub fn node_fqn(namespace: &str, node: &str) -> String {
    format!("{}/{node}", namespace.trim_end_matches('/'))
}

/// `from:=to` remaps with both sides resolved.
pub fn resolve_remaps(remaps: &[(String, String)], namespace: &str, node_fqn: &str) -> Vec<(String, String)> {
    remaps
        .iter()
        .map(|(f, t)| (resolve(f, namespace, node_fqn), resolve(t, namespace, node_fqn)))
        .collect()
}

/// `full` (resolved) after the first resolved remap whose `from` it is.
pub fn remapped(full: String, resolved_remaps: &[(String, String)]) -> String {
    resolved_remaps
        .iter()
        .find(|(f, _)| *f == full)
        .map_or(full, |(_, t)| t.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_resolve_and_remap_as_in_rcl() {
        let (ns, node) = ("/farm/t7", "/farm/t7/gearbox_sim");
        assert_eq!(node_fqn(ns, "gearbox_sim"), node);
        assert_eq!(node_fqn("/", "gearbox_sim"), "/gearbox_sim");
        assert_eq!(resolve("state", ns, node), "/farm/t7/state");
        assert_eq!(resolve("/tf", ns, node), "/tf");
        assert_eq!(
            resolve("~/get_parameters", ns, node),
            "/farm/t7/gearbox_sim/get_parameters"
        );
        assert_eq!(resolve("state", "/", "/gearbox_sim"), "/state");
        let remaps = resolve_remaps(
            &[("/tf".into(), "tf".into()), ("tooth_forces".into(), "/forces".into())],
            ns,
            node,
        );
        assert_eq!(remapped("/tf".into(), &remaps), "/farm/t7/tf");
        assert_eq!(remapped("/farm/t7/tooth_forces".into(), &remaps), "/forces");
        assert_eq!(remapped("/farm/t7/state".into(), &remaps), "/farm/t7/state");
    }
}

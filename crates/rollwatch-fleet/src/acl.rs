//! The router's access rules for a fleet (Zenoh's `access_control`): each tractor, known
//! by its certificate's common name, may publish, declare its token and queryables, and
//! reply only under `rollwatch/<fleet>/<its name>/**`; the office may subscribe and
//! query the fleet and receive, never publish. Everything else is denied, so a stolen
//! tractor certificate speaks only for that tractor, and the office's cannot speak for
//! any. Needs mutual TLS (the names come from the certificates).

use serde_json::{Value, json};

use crate::keys::ROOT;

/// The `access_control` table for `fleet`, its `tractors` and `offices` (common names).
pub fn access_control(fleet: &str, tractors: &[String], offices: &[String]) -> Value {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for t in tractors {
        let own = format!("{ROOT}/{fleet}/{t}/**");
        rules.push(json!({
            "id": format!("tractor-{t}-speaks"),
            "messages": ["put", "delete", "declare_queryable", "liveliness_token", "reply"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [own],
        }));
        // Told of the office's subscriptions (a publisher sends only where one
        // listens; they are wildcards over the fleet) and asked its queries.
        rules.push(json!({
            "id": format!("tractor-{t}-is-asked"),
            "messages": ["query", "declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [format!("{ROOT}/{fleet}/**")],
        }));
        subjects.push(json!({ "id": format!("tractor-{t}"), "cert_common_names": [t] }));
        policies.push(json!({
            "rules": [format!("tractor-{t}-speaks"), format!("tractor-{t}-is-asked")],
            "subjects": [format!("tractor-{t}")],
        }));
    }
    let all = format!("{ROOT}/{fleet}/**");
    rules.push(json!({
        "id": "office-asks",
        "messages": ["declare_subscriber", "query", "declare_liveliness_subscriber", "liveliness_query"],
        "flows": ["ingress"],
        "permission": "allow",
        "key_exprs": [all],
    }));
    rules.push(json!({
        "id": "office-hears",
        "messages": ["put", "delete", "reply", "liveliness_token", "declare_queryable"],
        "flows": ["egress"],
        "permission": "allow",
        "key_exprs": [all],
    }));
    for o in offices {
        subjects.push(json!({ "id": format!("office-{o}"), "cert_common_names": [o] }));
    }
    if !offices.is_empty() {
        policies.push(json!({
            "rules": ["office-asks", "office-hears"],
            "subjects": offices.iter().map(|o| format!("office-{o}")).collect::<Vec<_>>(),
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_router_with_these_rules_is_a_zenoh_configuration() {
        let acl = access_control("farm", &["t1".into(), "t2".into()], &["office".into()]);
        let tls = crate::link::TlsFiles {
            root_ca: Some("/ca.pem".into()),
            cert: Some("/router.pem".into()),
            key: Some("/router.key".into()),
        };
        let c = crate::link::router(&["tls/127.0.0.1:7447".into()], &tls, Some(acl));
        crate::link::check(&c).unwrap();
        assert_eq!(c["transport"]["link"]["tls"]["enable_mtls"], true);
        let text = c.to_string();
        assert!(text.contains("rollwatch/farm/t2/**"));
    }

    /// config/fleet/router.json5 is what `--print-router-config` makes for its header's
    /// command, and Zenoh reads it as a file.
    #[test]
    fn the_example_router_file_is_the_generators_and_zenohs() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/fleet/router.json5"
        );
        zenoh::Config::from_file(path).unwrap();
        let text = std::fs::read_to_string(path).unwrap();
        let json: String = text.lines().filter(|l| !l.starts_with("//")).collect();
        let file: Value = serde_json::from_str(&json).unwrap();
        let tls = crate::link::TlsFiles {
            root_ca: Some("/etc/rollwatch/fleet/ca.pem".into()),
            cert: Some("/etc/rollwatch/fleet/office.example.pem".into()),
            key: Some("/etc/rollwatch/fleet/office.example.key".into()),
        };
        let acl = access_control(
            "north-farm",
            &["deere-6155r-2".into(), "fendt-724".into()],
            &["office".into()],
        );
        let made = crate::link::router(&["tls/0.0.0.0:7447".into()], &tls, Some(acl));
        assert_eq!(
            file, made,
            "config/fleet/router.json5 differs from the generator's"
        );
    }
}

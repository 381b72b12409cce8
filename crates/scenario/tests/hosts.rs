use ptswarm_scenario::{Placed, Scenario};

use crate::common::{edit, load, refused, BASE};

const HOSTS: &str = r#"
[[host]]
name = "a"
listen = "tcp/10.77.0.1:7447"

[[host]]
name = "b"
listen = "tcp/0.0.0.0:7447"
connect = "tcp/10.77.0.2:7447"
"#;

fn two_hosts() -> String {
    let text = edit(
        BASE,
        &[(
            "neighbours = [\"F1\"]",
            "neighbours = [\"F1\"]\nhost = \"b\"",
        )],
    );
    format!("{text}{HOSTS}")
}

#[test]
fn no_host_table_means_one_host_works() {
    let sut = load(BASE).unwrap();
    assert!(sut.hosts.is_none());
}

#[test]
fn hosts_place_each_process_and_number_its_port_works() {
    let sut: Scenario = load(&two_hosts()).unwrap();
    let h = sut.hosts.expect("hosts");
    assert_eq!(h.hosts.len(), 2);
    // Defaults: the plant, the leader and F1 on the first host.
    assert_eq!((h.plant, h.leader, h.followers.clone()), (0, 0, vec![0, 1]));
    assert!(h.is_split());
    assert_eq!(
        h.roles_on(0),
        [Placed::Plant, Placed::Leader, Placed::Follower(0)]
    );
    assert_eq!(
        h.listen_endpoint(Placed::Leader).to_string(),
        "tcp/10.77.0.1:7448"
    );
    assert_eq!(
        h.listen_endpoint(Placed::Follower(1)).to_string(),
        "tcp/0.0.0.0:7447"
    );
    assert_eq!(
        h.connect_endpoint(Placed::Follower(1)).to_string(),
        "tcp/10.77.0.2:7447"
    );
}

#[test]
fn placement_moves_the_plant_and_the_leader_works() {
    let text = format!(
        "{}\n[placement]\nplant = \"b\"\nleader = \"b\"\n",
        two_hosts()
    );
    let h = load(&text).unwrap().hosts.unwrap();
    assert_eq!((h.plant, h.leader), (1, 1));
    assert_eq!(h.roles_on(1)[2], Placed::Follower(1));
}

#[test]
fn unknown_host_is_refused_works() {
    let text = two_hosts().replace("host = \"b\"", "host = \"c\"");
    refused(
        &text,
        "host = \"c\"",
        "follower[1].host",
        "unknown host \"c\" (known: a, b)",
    );
}

#[test]
fn host_without_a_host_table_is_refused_works() {
    let text = edit(
        BASE,
        &[(
            "neighbours = [\"F1\"]",
            "neighbours = [\"F1\"]\nhost = \"b\"",
        )],
    );
    refused(
        &text,
        "host = \"b\"",
        "follower[1].host",
        "no [[host]] table",
    );
}

#[test]
fn unknown_placement_host_is_refused_works() {
    let text = format!("{}\n[placement]\nplant = \"z\"\n", two_hosts());
    refused(
        &text,
        "plant = \"z\"",
        "placement.plant",
        "unknown host \"z\"",
    );
}

#[test]
fn host_without_endpoints_is_refused_works() {
    let text = two_hosts().replace("listen = \"tcp/10.77.0.1:7447\"\n", "");
    refused(&text, "name = \"a\"", "host[0].name", "has no endpoints");
}

#[test]
fn duplicate_endpoints_are_refused_works() {
    // Host a's three processes take 7447-7449 of 10.77.0.1: b may not start at 7449 there.
    let text = two_hosts()
        .replace("tcp/0.0.0.0:7447", "tcp/10.77.0.1:7449")
        .replace("connect = \"tcp/10.77.0.2:7447\"\n", "");
    refused(
        &text,
        "listen = \"tcp/10.77.0.1:7449\"",
        "host[1].listen",
        "duplicate endpoints",
    );
}

#[test]
fn bad_endpoint_is_refused_works() {
    let text = two_hosts().replace("tcp/10.77.0.1:7447", "udp/10.77.0.1:7447");
    refused(
        &text,
        "listen = \"udp/",
        "host[0].listen",
        "expected tcp/<address>:<port>",
    );
    let text = two_hosts().replace("tcp/10.77.0.1:7447", "tcp/10.77.0.1:0");
    refused(
        &text,
        "listen = \"tcp/10.77.0.1:0\"",
        "host[0].listen",
        "port must be 1 to 65535",
    );
}

#[test]
fn duplicate_host_name_is_refused_works() {
    let text = two_hosts()
        .replace("host = \"b\"", "host = \"a\"")
        .replace("name = \"b\"", "name = \"a\" # again");
    refused(
        &text,
        "name = \"a\" # again",
        "host[1].name",
        "already defined",
    );
}

#[test]
fn relayed_host_needs_one_port_works() {
    // Host a relayed: its 3 roles share the relay's base port, so b may take 7448 on the same
    // address (which 3 roles of their own would overlap).
    let text = edit(
        &two_hosts(),
        &[
            (
                "listen = \"tcp/10.77.0.1:7447\"",
                "listen = \"tcp/10.77.0.1:7447\"\nrelay = true",
            ),
            (
                "listen = \"tcp/0.0.0.0:7447\"\nconnect = \"tcp/10.77.0.2:7447\"",
                "listen = \"tcp/10.77.0.1:7448\"",
            ),
        ],
    );
    let h = load(&text).unwrap().hosts.unwrap();
    assert!(h.relayed(0) && !h.relayed(1));
    assert_eq!((h.ports_of(0), h.ports_of(1)), (1, 1));
    assert_eq!(h.relay_listen(0).to_string(), "tcp/10.77.0.1:7447");
    assert_eq!(h.relay_connect(0).to_string(), "tcp/10.77.0.1:7447");
    // Without the relay, a's roles take 7447-7449 and overlap b's 7448.
    let unrelayed = text.replace("relay = true\n", "");
    refused(
        &unrelayed,
        "listen = \"tcp/10.77.0.1:7448\"",
        "host[1].listen",
        "duplicate endpoints",
    );
}

#[test]
fn relay_must_be_a_boolean_works() {
    let text = edit(
        &two_hosts(),
        &[(
            "listen = \"tcp/10.77.0.1:7447\"",
            "listen = \"tcp/10.77.0.1:7447\"\nrelay = \"yes\"",
        )],
    );
    refused(&text, "relay = \"yes\"", "host[0].relay", "");
}

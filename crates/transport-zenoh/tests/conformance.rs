//! The conformance suite of `ptswarm-transport` over Zenoh. A killed follower is a real
//! process: this test binary re-run as `doomed_follower_child` (with its arguments in the
//! environment), connected to this process's session over TCP, killed with SIGKILL.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ptswarm_transport::conformance::Doomed;
use ptswarm_transport::{Backend, Follower, WaitStrategy};
use ptswarm_transport_zenoh::{free_local_port, open_session, Zenoh, CONNECT_ENV, LISTEN_ENV};

/// `run-id n index` of the doomed follower, when this binary runs as one.
const DOOMED_ENV: &str = "PTSWARM_TEST_DOOMED";

/// Not a test of its own: the doomed follower when [`DOOMED_ENV`] is set (else it returns).
#[test]
fn doomed_follower_child() {
    let Ok(args) = std::env::var(DOOMED_ENV) else {
        return;
    };
    let a: Vec<&str> = args.split(' ').collect();
    let (run_id, n, index) = (a[0], a[1].parse::<usize>().unwrap(), a[2].parse().unwrap());
    let _f = Follower::<Zenoh>::new(run_id, index, &[None], &[], n, WaitStrategy::Block)
        .expect("doomed follower");
    println!("ready");
    let _ = std::io::stdout().flush();
    std::thread::sleep(Duration::from_secs(60));
}

fn doomed(run_id: &str, n: usize, index: usize) -> Doomed {
    let plan = open_session().expect("zenoh session");
    let port = free_local_port().expect("free port");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "doomed_follower_child",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(DOOMED_ENV, format!("{run_id} {n} {index}"))
        .env(CONNECT_ENV, plan.listen.join(","))
        .env(LISTEN_ENV, format!("tcp/127.0.0.1:{port}"))
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn the doomed follower");
    let mut out = BufReader::new(child.stdout.take().expect("stdout"));
    let mut line = String::new();
    while !line.contains("ready") {
        line.clear();
        assert!(
            out.read_line(&mut line).expect("read") > 0,
            "doomed follower did not start"
        );
    }
    // Its link to this process comes up in the background: wait for its token.
    let names = ptswarm_msgs::ServiceNames::new(run_id).unwrap();
    let own = format!("/uav/{index}");
    let give_up = Instant::now() + Duration::from_secs(5);
    while !Zenoh::run_resources(&names)
        .expect("resources")
        .iter()
        .any(|r| r.ends_with(&own))
    {
        assert!(
            Instant::now() < give_up,
            "the doomed follower never connected"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    Box::new(move || {
        child.kill().expect("SIGKILL");
        let _ = child.wait();
    })
}

ptswarm_transport::conformance_suite!(Zenoh, doomed = doomed);

/// Proves that this process's TCP link to a peer process does not linger on close: Zenoh sets
/// `SO_LINGER` (10 s) on every link, and the session turns it off when the peer's token
/// arrives (see `ptswarm_transport_zenoh::linger`; with the linger time, closing a cut link
/// blocked a Zenoh thread until the network came back).
#[test]
fn a_peers_tcp_link_does_not_linger_on_close_works() {
    let kill = doomed("zlinger", 2, 1);
    let give_up = Instant::now() + Duration::from_secs(5);
    let sockets = loop {
        let sockets = ptswarm_transport_zenoh::linger::tcp_sockets_lingering();
        if (!sockets.is_empty() && sockets.iter().all(|l| !l)) || Instant::now() > give_up {
            break sockets;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    kill();
    assert!(!sockets.is_empty(), "no TCP socket in this process");
    assert!(
        sockets.iter().all(|l| !l),
        "TCP sockets with a linger time (true): {sockets:?}"
    );
}

//! The conformance suite of `ptswarm-transport`, once per process backend (the in-process
//! backend runs it in `ptswarm-transport`'s own unit tests). A killed follower is a real
//! process (`doomed_follower`) killed with SIGKILL.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ptswarm_transport::conformance::Doomed;
use ptswarm_transports::TransportKind;

/// Starts `doomed_follower` for `kind` and returns what SIGKILLs (and reaps) it.
fn doomed(kind: TransportKind) -> impl Fn(&str, usize, usize) -> Doomed {
    move |run_id, n, index| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_doomed_follower"));
        if kind == TransportKind::Zenoh {
            // The child connects to this process's session (opened here if needed) and
            // listens on a port of its own.
            let plan = ptswarm_transport_zenoh::open_session().expect("zenoh session");
            let port = ptswarm_transport_zenoh::free_local_port().expect("free port");
            cmd.env(ptswarm_transport_zenoh::CONNECT_ENV, plan.listen.join(","))
                .env(
                    ptswarm_transport_zenoh::LISTEN_ENV,
                    format!("tcp/127.0.0.1:{port}"),
                );
        }
        let mut child = cmd
            .args([kind.as_str(), run_id, &n.to_string(), &index.to_string()])
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn doomed_follower");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("read ready");
        assert_eq!(line.trim(), "ready", "doomed_follower did not start");
        if kind == TransportKind::Zenoh {
            // Its link to this process comes up in the background: wait for its token.
            let give_up = Instant::now() + Duration::from_secs(5);
            let own = format!("/uav/{index}");
            while !ptswarm_transports::run_resources(kind, run_id)
                .expect("resources")
                .iter()
                .any(|r| r.ends_with(&own))
            {
                assert!(Instant::now() < give_up, "the doomed follower never connected");
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        Box::new(move || {
            // `Child::kill` sends SIGKILL.
            child.kill().expect("SIGKILL");
            let _ = child.wait();
        })
    }
}

mod iceoryx2 {
    ptswarm_transport::conformance_suite!(
        ptswarm_transport_iceoryx2::Iceoryx2,
        doomed = super::doomed(super::TransportKind::Iceoryx2)
    );
}

mod uds {
    ptswarm_transport::conformance_suite!(
        ptswarm_transport_uds::Uds,
        doomed = super::doomed(super::TransportKind::Uds)
    );
}

mod zenoh {
    ptswarm_transport::conformance_suite!(
        ptswarm_transport_zenoh::Zenoh,
        doomed = super::doomed(super::TransportKind::Zenoh)
    );
}

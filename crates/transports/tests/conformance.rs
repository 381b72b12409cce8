//! The conformance suite of `ptswarm-transport`, once per process backend (the in-process
//! backend runs it in `ptswarm-transport`'s own unit tests). A killed follower is a real
//! process (`doomed_follower`) killed with SIGKILL.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use ptswarm_transport::conformance::Doomed;
use ptswarm_transports::TransportKind;

/// Starts `doomed_follower` for `kind` and returns what SIGKILLs (and reaps) it.
fn doomed(kind: TransportKind) -> impl Fn(&str, usize, usize) -> Doomed {
    move |run_id, n, index| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_doomed_follower"))
            .args([kind.as_str(), run_id, &n.to_string(), &index.to_string()])
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn doomed_follower");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("read ready");
        assert_eq!(line.trim(), "ready", "doomed_follower did not start");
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

// Zenoh: crates/transport-zenoh/tests/conformance.rs (it needs no other backend).

//! Fault fixture for `tests/uds.rs` (`dead_peers_reports_sigkilled_follower_works`): claims
//! follower 0 of the run given as the first argument, prints `ready`, and waits to be killed.
fn main() {
    let run_id = std::env::args()
        .nth(1)
        .expect("usage: uds_killed_follower RUN_ID");
    let _follower = ptswarm_uds::UdsFollower::new(
        &run_id,
        0,
        &[None],
        &[],
        1,
        ptswarm_transport::WaitStrategy::Block,
    )
    .expect("cannot create the follower endpoint");
    println!("ready");
    std::thread::sleep(std::time::Duration::from_secs(60));
}

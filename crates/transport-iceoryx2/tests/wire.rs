//! The payload wrapper iceoryx2 sees keeps the documented layouts and type names (foreign C,
//! C++ and Python clients match on them). Also makes `cargo test --workspace` build this
//! package's `rogue_publisher` fixture for the root e2e tests.

use iceoryx2::prelude::ZeroCopySend;
use ptswarm_msgs::Message;
use ptswarm_msgs::{ClockMsg, CmdMsg, PingMsg, ShareMsg, StateMsg, TelemetryMsg};
use ptswarm_transport_iceoryx2::Wire;

#[test]
fn wire_keeps_layout_and_type_names_works() {
    fn check<M: Message>(size: usize) {
        assert_eq!(core::mem::size_of::<Wire<M>>(), size);
        assert_eq!(core::mem::align_of::<Wire<M>>(), 8);
        // SAFETY: type_name has no preconditions; it is unsafe only to implement.
        assert_eq!(
            unsafe { <Wire<M> as ZeroCopySend>::type_name() },
            M::TYPE_NAME
        );
    }
    check::<StateMsg>(160);
    check::<ClockMsg>(40);
    check::<ShareMsg>(88);
    check::<CmdMsg>(328);
    check::<TelemetryMsg>(4272);
    check::<PingMsg>(32);
}

//! Log time of a recording: simulated time from a fixed epoch.

/// Log time (ns) of simulated time `t = 0`: the Unix epoch, 1970-01-01T00:00:00Z.
///
/// Every message of a recording is stamped `SIM_EPOCH_NS + k * dt` (in ns) for tick `k`, so
/// Foxglove's timeline reads in seconds of the run (Foxglove shows a time less than a year after
/// the epoch as elapsed seconds) and two recordings of the same scenario line up exactly.
pub const SIM_EPOCH_NS: u64 = 0;

/// The integration step in whole nanoseconds (`dt` rounded to the nearest ns, at least 1).
pub fn dt_ns(dt: f64) -> u64 {
    ((dt * 1e9).round() as u64).max(1)
}

/// Log time (ns) of tick `tick` with step `dt`.
pub fn log_time_ns(tick: u64, dt: f64) -> u64 {
    SIM_EPOCH_NS.saturating_add(tick.saturating_mul(dt_ns(dt)))
}

/// The same time as a Foxglove [`Timestamp`](foxglove::messages::Timestamp) (saturating at
/// its range).
pub fn timestamp(log_time_ns: u64) -> foxglove::messages::Timestamp {
    let sec = (log_time_ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32;
    let nsec = (log_time_ns % 1_000_000_000) as u32;
    foxglove::messages::Timestamp::new(sec, nsec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_map_to_whole_nanoseconds_of_simulated_time() {
        assert_eq!(dt_ns(0.001), 1_000_000);
        assert_eq!(log_time_ns(0, 0.001), SIM_EPOCH_NS);
        assert_eq!(log_time_ns(30_000, 0.001), 30_000_000_000);
        let ts = timestamp(log_time_ns(1_500, 0.001));
        assert_eq!((ts.sec(), ts.nsec()), (1, 500_000_000));
    }
}

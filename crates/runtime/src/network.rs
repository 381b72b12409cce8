//! The pure, seeded network model and the zero-order hold of the neighbour shares.
//!
//! Who receives which share when is decided here, by a function of the scenario's `[network]`
//! table alone: every random draw is a counter-based hash of `(seed, edge, send tick, stream)`,
//! and the Gilbert-Elliott chain of an edge is stepped once per tick from tick 0. So the
//! single-process `sim`, every follower process, and a follower restarted mid-run compute the
//! same answer without talking to each other — which keeps `sim` and `launch` bit-identical
//! under impairments.
//!
//! - [`EdgeChannel`]: one directed edge, `(send tick) -> arrives at tick a | lost`.
//! - [`NeighbourInbox`]: one follower's in-edges; buffers each received share until its arrival
//!   tick and selects, per in-neighbour, the newest share that has arrived (zero-order hold),
//!   with its age.
//!
//! With no impairment every share arrives in the tick it was sent, with age 0: the run is the
//! ideal lock-step of old, bit for bit.

use ptswarm_control::Share;
use ptswarm_scenario::{Impairment, Jitter, Neighbour, Scenario};

/// The model's answer for one share.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// The share is never received.
    Lost,
    /// The share is received at this tick (>= the send tick).
    At(u64),
}

/// Streams of independent draws per `(edge, tick)`.
const STREAM_LOSS: u64 = 1;
const STREAM_BURST_STEP: u64 = 2;
const STREAM_BURST_LOSS: u64 = 3;
const STREAM_JITTER_A: u64 = 4;
const STREAM_JITTER_B: u64 = 5;

/// SplitMix64's finaliser: a bijective 64-bit mixer.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform draw in `[0, 1)` for `(seed, edge, tick, stream)`: counter-based, stateless.
pub fn draw(seed: u64, edge: u64, tick: u64, stream: u64) -> f64 {
    let h = mix(mix(mix(mix(seed) ^ edge) ^ tick) ^ stream);
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The key of the edge `from -> to` in the draws: the leader is sender 0, follower `j` is
/// sender `j + 1`.
pub fn edge_key(from: Neighbour, to: usize) -> u64 {
    let sender = match from {
        Neighbour::Leader => 0u64,
        Neighbour::Follower(j) => j as u64 + 1,
    };
    (sender << 32) | to as u64
}

/// One directed edge of the model.
#[derive(Debug, Clone)]
pub struct EdgeChannel {
    imp: Impairment,
    seed: u64,
    key: u64,
    /// Milliseconds per tick.
    tick_ms: f64,
    /// Shares sent before this tick are delivered at once.
    start: u64,
    /// Gilbert-Elliott state at tick `burst_at` (`true` = bad).
    burst_bad: bool,
    burst_at: u64,
}

impl EdgeChannel {
    /// The edge `from -> to` of `scenario`.
    pub fn new(scenario: &Scenario, from: Neighbour, to: usize) -> Self {
        Self::with(
            scenario.network.edge(from, to),
            scenario.network.seed,
            edge_key(from, to),
            scenario.dt * 1e3,
        )
        .starting_at(scenario.network.start_tick)
    }

    /// The same edge, ideal for the shares sent before `tick`.
    pub fn starting_at(mut self, tick: u64) -> Self {
        self.start = tick;
        self
    }

    /// An edge with impairment `imp`, seed `seed`, key `key` and `tick_ms` ms per tick.
    pub fn with(imp: Impairment, seed: u64, key: u64, tick_ms: f64) -> Self {
        Self {
            imp,
            seed,
            key,
            tick_ms,
            start: 0,
            burst_bad: false,
            burst_at: 0,
        }
    }

    /// The impairment of the edge.
    pub fn impairment(&self) -> &Impairment {
        &self.imp
    }

    fn u(&self, tick: u64, stream: u64) -> f64 {
        draw(self.seed, self.key, tick, stream)
    }

    /// The Gilbert-Elliott state at `tick` (stepped from tick 0; queries in increasing tick
    /// order cost one step each, an earlier tick replays from 0).
    fn burst_state(&mut self, ge: &ptswarm_scenario::GilbertElliott, tick: u64) -> bool {
        if tick < self.burst_at {
            self.burst_bad = false;
            self.burst_at = 0;
        }
        while self.burst_at < tick {
            self.burst_at += 1;
            let u = self.u(self.burst_at, STREAM_BURST_STEP);
            self.burst_bad = if self.burst_bad {
                u >= ge.p_bg
            } else {
                u < ge.p_gb
            };
        }
        self.burst_bad
    }

    /// Extra delay of the share sent at `tick`, in ticks.
    fn jitter_ticks(&self, tick: u64) -> u64 {
        let ms = match self.imp.jitter {
            Jitter::None => return 0,
            Jitter::Uniform { min_ms, max_ms } => {
                min_ms + (max_ms - min_ms) * self.u(tick, STREAM_JITTER_A)
            }
            Jitter::Exponential { mean_ms } => {
                -mean_ms * (1.0 - self.u(tick, STREAM_JITTER_A)).ln()
            }
            Jitter::Normal { mean_ms, std_ms } => {
                // Box-Muller.
                let u1 = 1.0 - self.u(tick, STREAM_JITTER_A);
                let u2 = self.u(tick, STREAM_JITTER_B);
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                mean_ms + std_ms * z
            }
        };
        let ticks = (ms / self.tick_ms).round();
        if ticks.is_finite() && ticks > 0.0 {
            ticks.min(u32::MAX as f64) as u64
        } else {
            0
        }
    }

    /// What happens to the share sent at `tick`.
    pub fn delivery(&mut self, tick: u64) -> Delivery {
        if self.imp.is_none() || tick < self.start {
            return Delivery::At(tick);
        }
        let mut lost = self.imp.loss > 0.0 && self.u(tick, STREAM_LOSS) < self.imp.loss;
        if let Some(ge) = self.imp.burst {
            let bad = self.burst_state(&ge, tick);
            let p = if bad { ge.loss_bad } else { ge.loss_good };
            lost |= p > 0.0 && self.u(tick, STREAM_BURST_LOSS) < p;
        }
        if lost {
            return Delivery::Lost;
        }
        Delivery::At(
            tick.saturating_add(self.imp.delay_ticks)
                .saturating_add(self.jitter_ticks(tick)),
        )
    }
}

/// The share a follower used for one in-neighbour at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UsedShare {
    /// The share.
    pub share: Share,
    /// The tick it was sent at.
    pub sent: u64,
    /// Its age: the current tick minus `sent` (ticks).
    pub age: u64,
}

/// One in-neighbour's buffer: the newest arrived share, and those still in flight.
#[derive(Debug, Clone, Default)]
struct Slot {
    current: Option<(u64, Share)>,
    /// `(arrival tick, send tick, share)`.
    in_flight: Vec<(u64, u64, Share)>,
}

/// A follower's in-edges: the model's decisions, the shares in flight, and the zero-order hold.
///
/// Per tick `k`, in order: [`begin_tick`](Self::begin_tick)`(k)`; for every slot that
/// [`expects`](Self::expects) its share, [`receive`](Self::receive) the in-neighbour's
/// `share[k]`; then [`select`](Self::select). A slot whose share the model dropped is never
/// waited for; a delayed share is received at its send tick and held back until it arrives.
#[derive(Debug, Clone)]
pub struct NeighbourInbox {
    channels: Vec<EdgeChannel>,
    slots: Vec<Slot>,
    /// The current tick's decision per slot.
    decision: Vec<Delivery>,
    tick: u64,
    used: Vec<Option<UsedShare>>,
}

impl NeighbourInbox {
    /// The inbox of follower `index` of `scenario`, one slot per in-neighbour in file order.
    pub fn new(scenario: &Scenario, index: usize) -> Self {
        let channels: Vec<EdgeChannel> = scenario.followers[index]
            .neighbours
            .iter()
            .map(|&nb| EdgeChannel::new(scenario, nb, index))
            .collect();
        Self::from_channels(channels)
    }

    /// An inbox over the given channels (slot `k` is channel `k`).
    pub fn from_channels(channels: Vec<EdgeChannel>) -> Self {
        let n = channels.len();
        Self {
            channels,
            slots: vec![Slot::default(); n],
            decision: vec![Delivery::Lost; n],
            tick: 0,
            used: vec![None; n],
        }
    }

    /// Decides the fate of every in-neighbour's share sent at `tick` (call once per tick).
    pub fn begin_tick(&mut self, tick: u64) {
        self.tick = tick;
        for (d, ch) in self.decision.iter_mut().zip(&mut self.channels) {
            *d = ch.delivery(tick);
        }
    }

    /// Whether slot `k`'s share of the current tick will ever be received (else: do not wait
    /// for it).
    pub fn expects(&self, k: usize) -> bool {
        self.decision[k] != Delivery::Lost
    }

    /// The in-neighbour of slot `k` sent `share` at the current tick: hold it until its
    /// arrival tick. Ignored if the model dropped it.
    pub fn receive(&mut self, k: usize, share: Share) {
        if let Delivery::At(arrival) = self.decision[k] {
            self.slots[k].in_flight.push((arrival, self.tick, share));
        }
    }

    /// Per slot, the newest share (by send tick) that has arrived by the current tick, with its
    /// age; `None` while nothing has arrived yet.
    pub fn select(&mut self) -> &[Option<UsedShare>] {
        let now = self.tick;
        for (slot, used) in self.slots.iter_mut().zip(&mut self.used) {
            for &(arrival, sent, share) in &slot.in_flight {
                if arrival <= now && slot.current.is_none_or(|(s, _)| sent > s) {
                    slot.current = Some((sent, share));
                }
            }
            let newest = slot.current.map_or(0, |(s, _)| s);
            let have = slot.current.is_some();
            slot.in_flight
                .retain(|&(arrival, sent, _)| arrival > now && (!have || sent > newest));
            *used = slot.current.map(|(sent, share)| UsedShare {
                share,
                sent,
                age: now - sent,
            });
        }
        &self.used
    }

    /// The last [`select`](Self::select)ion.
    pub fn used(&self) -> &[Option<UsedShare>] {
        &self.used
    }

    /// True when no slot has ever delivered a share (the follower has nothing to track).
    pub fn starved(&self) -> bool {
        self.used.iter().all(Option::is_none)
    }

    /// The ages of the last selection, for the trace: slot order, [`SHARE_AGE_NONE`] where
    /// nothing was used, at most [`SHARE_AGE_SLOTS`] slots.
    pub fn ages(&self) -> [u32; SHARE_AGE_SLOTS] {
        let mut out = [SHARE_AGE_NONE; SHARE_AGE_SLOTS];
        for (o, u) in out.iter_mut().zip(&self.used) {
            if let Some(u) = u {
                *o = u.age.min(u32::MAX as u64 - 1) as u32;
            }
        }
        out
    }
}

/// Share-age slots recorded per vehicle and tick (the first in-neighbours in file order).
pub const SHARE_AGE_SLOTS: usize = ptswarm_trace::record::SHARE_AGE_SLOTS;

/// The recorded age of a slot without a share (no such in-neighbour, or nothing arrived).
pub const SHARE_AGE_NONE: u32 = ptswarm_trace::record::SHARE_AGE_NONE;

const _: () = assert!(SHARE_AGE_SLOTS == ptswarm_msgs::SHARE_AGE_SLOTS);

/// What a follower whose in-neighbours delivered nothing yet tracks: the point where it was
/// when it started holding, at rest. `anchor` keeps that point while the hold lasts; it is
/// cleared as soon as a share is there. Returns the leader share to use while holding.
pub fn hold_when_starved(starved: bool, own: &Share, anchor: &mut Option<Share>) -> Option<Share> {
    if starved {
        Some(*anchor.get_or_insert(Share {
            x1: own.x1,
            x2: [0.0; 3],
        }))
    } else {
        *anchor = None;
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptswarm_scenario::GilbertElliott;

    fn share(x: f64) -> Share {
        Share {
            x1: [x, 0.0, 0.0],
            x2: [0.0; 3],
        }
    }

    fn channel(imp: Impairment, seed: u64) -> EdgeChannel {
        EdgeChannel::with(imp, seed, edge_key(Neighbour::Follower(0), 1), 1.0)
    }

    #[test]
    fn draws_are_uniform_enough_works() {
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|k| draw(1, 7, k, STREAM_LOSS)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.01, "mean {mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
        let below = xs.iter().filter(|&&x| x < 0.1).count() as f64 / n as f64;
        assert!((below - 0.1).abs() < 0.005, "{below}");
        assert_ne!(draw(1, 7, 3, 1), draw(2, 7, 3, 1));
        assert_ne!(draw(1, 7, 3, 1), draw(1, 8, 3, 1));
        assert_ne!(draw(1, 7, 3, 1), draw(1, 7, 3, 2));
    }

    #[test]
    fn impairment_starts_at_its_start_tick_works() {
        let imp = Impairment {
            delay_ticks: 4,
            ..Impairment::NONE
        };
        let mut ch = channel(imp, 3).starting_at(10);
        for k in 0..10 {
            assert_eq!(ch.delivery(k), Delivery::At(k));
        }
        for k in 10..20 {
            assert_eq!(ch.delivery(k), Delivery::At(k + 4));
        }
    }

    #[test]
    fn ideal_edge_delivers_every_share_at_once_works() {
        let mut ch = channel(Impairment::NONE, 3);
        for k in 0..1000 {
            assert_eq!(ch.delivery(k), Delivery::At(k));
        }
    }

    #[test]
    fn fixed_delay_and_loss_rate_works() {
        let imp = Impairment {
            delay_ticks: 7,
            loss: 0.25,
            ..Impairment::NONE
        };
        let mut ch = channel(imp, 11);
        let n = 40_000;
        let mut lost = 0;
        for k in 0..n {
            match ch.delivery(k) {
                Delivery::Lost => lost += 1,
                Delivery::At(a) => assert_eq!(a, k + 7),
            }
        }
        let rate = lost as f64 / n as f64;
        assert!((rate - 0.25).abs() < 0.01, "{rate}");
    }

    #[test]
    fn gilbert_elliott_is_bursty_and_replayable_works() {
        let ge = GilbertElliott {
            p_gb: 0.01,
            p_bg: 0.1,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        let imp = Impairment {
            burst: Some(ge),
            ..Impairment::NONE
        };
        let mut ch = channel(imp, 5);
        let n = 200_000u64;
        let seq: Vec<Delivery> = (0..n).map(|k| ch.delivery(k)).collect();
        let lost = seq.iter().filter(|d| **d == Delivery::Lost).count() as f64 / n as f64;
        assert!(
            (lost - ge.mean_loss()).abs() < 0.02,
            "{lost} vs {}",
            ge.mean_loss()
        );
        // Bursty: a loss is followed by a loss far more often than the mean rate says.
        let pairs = seq
            .windows(2)
            .filter(|w| w[0] == Delivery::Lost && w[1] == Delivery::Lost)
            .count() as f64;
        let after_loss = pairs / seq.iter().filter(|d| **d == Delivery::Lost).count() as f64;
        assert!(after_loss > 0.8, "P(lost | lost) = {after_loss}");
        // Another process asking about a tick out of order gets the same answer.
        let mut fresh = channel(imp, 5);
        for k in [150_000u64, 10, 99_999, 10, 0] {
            assert_eq!(fresh.delivery(k), seq[k as usize], "tick {k}");
        }
    }

    #[test]
    fn jitter_stays_in_its_bounds_works() {
        let imp = Impairment {
            delay_ticks: 2,
            jitter: Jitter::Uniform {
                min_ms: 1.0,
                max_ms: 4.0,
            },
            ..Impairment::NONE
        };
        let mut ch = channel(imp, 9);
        let mut seen = [false; 4];
        for k in 0..10_000 {
            let Delivery::At(a) = ch.delivery(k) else {
                panic!("no loss configured")
            };
            let extra = a - k - 2;
            assert!((1..=4).contains(&extra), "{extra}");
            seen[extra as usize - 1] = true;
        }
        assert!(seen.iter().all(|s| *s));
        for jitter in [
            Jitter::Exponential { mean_ms: 3.0 },
            Jitter::Normal {
                mean_ms: 3.0,
                std_ms: 1.0,
            },
        ] {
            let mut ch = channel(
                Impairment {
                    jitter,
                    ..Impairment::NONE
                },
                9,
            );
            let n = 20_000;
            let sum: u64 = (0..n)
                .map(|k| match ch.delivery(k) {
                    Delivery::At(a) => a - k,
                    Delivery::Lost => panic!("no loss configured"),
                })
                .sum();
            let mean = sum as f64 / n as f64;
            assert!((mean - 3.0).abs() < 0.15, "{jitter:?}: mean {mean}");
        }
    }

    #[test]
    fn zero_order_hold_uses_newest_arrived_share_works() {
        // Delay 3, every 4th share lost.
        let imp = Impairment {
            delay_ticks: 3,
            ..Impairment::NONE
        };
        let mut inbox = NeighbourInbox::from_channels(vec![channel(imp, 1)]);
        for k in 0..20u64 {
            inbox.begin_tick(k);
            assert!(inbox.expects(0));
            if k % 4 != 1 {
                inbox.receive(0, share(k as f64));
            }
            let used = inbox.select()[0];
            if k < 3 {
                assert!(used.is_none() && inbox.starved(), "tick {k}");
                continue;
            }
            let u = used.unwrap();
            let want = if (k - 3) % 4 == 1 { k - 4 } else { k - 3 };
            assert_eq!(
                (u.sent, u.age, u.share),
                (want, k - want, share(want as f64))
            );
            assert_eq!(inbox.ages()[0], (k - want) as u32);
            assert_eq!(inbox.ages()[1], SHARE_AGE_NONE);
        }
    }

    #[test]
    fn reordered_shares_never_go_back_in_time_works() {
        let imp = Impairment {
            jitter: Jitter::Uniform {
                min_ms: 0.0,
                max_ms: 6.0,
            },
            ..Impairment::NONE
        };
        let mut inbox = NeighbourInbox::from_channels(vec![channel(imp, 4)]);
        let mut last_sent = None;
        let mut ch = channel(imp, 4);
        let mut arrivals = Vec::new();
        for k in 0..2_000u64 {
            inbox.begin_tick(k);
            inbox.receive(0, share(k as f64));
            if let Delivery::At(a) = ch.delivery(k) {
                arrivals.push((a, k));
            }
            if let Some(u) = inbox.select()[0] {
                assert!(last_sent.is_none_or(|s| u.sent >= s));
                // The newest share arrived by now, by an independent computation.
                let want = arrivals
                    .iter()
                    .filter(|(a, _)| *a <= k)
                    .map(|(_, s)| *s)
                    .max();
                assert_eq!(Some(u.sent), want);
                assert_eq!(u.share, share(u.sent as f64));
                last_sent = Some(u.sent);
            }
        }
    }

    #[test]
    fn total_loss_never_delivers_and_holds_works() {
        let imp = Impairment {
            loss: 1.0,
            ..Impairment::NONE
        };
        let mut inbox = NeighbourInbox::from_channels(vec![channel(imp, 2)]);
        let own = share(1.5);
        let mut anchor = None;
        for k in 0..500 {
            inbox.begin_tick(k);
            assert!(!inbox.expects(0));
            inbox.receive(0, share(9.0));
            assert!(inbox.select()[0].is_none());
            let moved = share(1.5 + k as f64);
            let held = hold_when_starved(inbox.starved(), &moved, &mut anchor);
            assert_eq!(held, Some(own), "the point of the first held tick stays");
        }
        assert_eq!(hold_when_starved(false, &own, &mut anchor), None);
        assert_eq!(anchor, None);
    }
}

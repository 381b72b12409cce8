//! The series every figure needs, reduced while `trace.bin` is read: a min/max envelope per
//! bucket of each channel (so that peaks survive), the trajectories, tick intervals and faults.

use std::path::Path;

use ptswarm_trace::record::{FaultRecord, Frame, TickRecord, VehicleRecord};
use ptswarm_trace::{TraceError, TraceReader};

/// End of the close-up window of Figs. 17-18 (s).
pub const CLOSEUP_S: f64 = 8.0;

/// A time series reduced to the min and the max of each bucket of `bucket` samples.
#[derive(Debug, Clone, Default)]
pub(crate) struct Envelope {
    bucket: usize,
    n: usize,
    lo: (f64, f64),
    hi: (f64, f64),
    pub(crate) pts: Vec<(f64, f64)>,
}

impl Envelope {
    pub(crate) fn new(bucket: usize) -> Self {
        Self {
            bucket: bucket.max(1),
            ..Self::default()
        }
    }

    pub(crate) fn push(&mut self, t: f64, v: f64) {
        if !v.is_finite() || !t.is_finite() {
            return;
        }
        if self.n == 0 {
            self.lo = (t, v);
            self.hi = (t, v);
        } else {
            if v < self.lo.1 {
                self.lo = (t, v);
            }
            if v > self.hi.1 {
                self.hi = (t, v);
            }
        }
        self.n += 1;
        if self.n >= self.bucket {
            self.flush();
        }
    }

    pub(crate) fn flush(&mut self) {
        if self.n == 0 {
            return;
        }
        let (a, b) = if self.lo.0 <= self.hi.0 {
            (self.lo, self.hi)
        } else {
            (self.hi, self.lo)
        };
        self.pts.push(a);
        if b != a {
            self.pts.push(b);
        }
        self.n = 0;
    }
}

/// The per-vehicle channels, three axes each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ch {
    P,
    V,
    Theta,
    Omega,
    Target,
    TargetV,
    PosErr,
    VelErr,
    X3,
    X4,
    S,
    Us,
    TauCmd,
    Tau,
}

const CH_COUNT: usize = 14;

fn channel(ch: Ch, tick: &TickRecord, v: &VehicleRecord) -> [f64; 3] {
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    match ch {
        Ch::P => v.p,
        Ch::V => v.v,
        Ch::Theta => v.theta,
        Ch::Omega => v.omega,
        Ch::Target => v.target,
        // Target velocity P_d' + Delta' = leader_v + (V - X2).
        Ch::TargetV => [
            tick.leader_v[0] + v.v[0] - v.x2[0],
            tick.leader_v[1] + v.v[1] - v.x2[1],
            tick.leader_v[2] + v.v[2] - v.x2[2],
        ],
        Ch::PosErr => sub(v.p, v.target),
        // X2 - P_d' = V - (P_d' + Delta'): the velocity tracking error.
        Ch::VelErr => sub(v.x2, tick.leader_v),
        Ch::X3 => v.x3,
        Ch::X4 => v.x4,
        Ch::S => v.s,
        Ch::Us => v.us,
        Ch::TauCmd => v.tau_cmd,
        Ch::Tau => v.tau,
    }
}

const ALL_CH: [Ch; CH_COUNT] = [
    Ch::P,
    Ch::V,
    Ch::Theta,
    Ch::Omega,
    Ch::Target,
    Ch::TargetV,
    Ch::PosErr,
    Ch::VelErr,
    Ch::X3,
    Ch::X4,
    Ch::S,
    Ch::Us,
    Ch::TauCmd,
    Ch::Tau,
];

#[derive(Debug, Clone)]
pub(crate) struct Vehicle {
    pub(crate) name: String,
    /// `[channel][axis]`.
    pub(crate) full: Vec<[Envelope; 3]>,
    /// X3 and S over 0..CLOSEUP_S at finer resolution.
    pub(crate) close_x3: [Envelope; 3],
    pub(crate) close_s: [Envelope; 3],
    pub(crate) traj: Vec<[f64; 3]>,
}

#[derive(Debug, Clone)]
pub(crate) struct Data {
    pub(crate) protocol: String,
    pub(crate) scenario: String,
    pub(crate) mode: String,
    pub(crate) t_end: f64,
    pub(crate) vehicles: Vec<Vehicle>,
    pub(crate) leader_p: [Envelope; 3],
    pub(crate) leader_v: [Envelope; 3],
    pub(crate) leader_traj: Vec<[f64; 3]>,
    /// Interval between consecutive recorded tick starts, per tick (us), when stamped.
    pub(crate) tick_intervals_us: Vec<f64>,
    pub(crate) faults: Vec<FaultRecord>,
    pub(crate) ticks: u64,
    pub(crate) truncated: bool,
    pub(crate) ended: bool,
}

fn envs(bucket: usize) -> [Envelope; 3] {
    std::array::from_fn(|_| Envelope::new(bucket))
}

impl Data {
    pub(crate) fn load(path: &Path, max_buckets: usize) -> Result<Self, TraceError> {
        let mut reader = TraceReader::open(path)?;
        let h = reader.header().clone();
        let step = h.dt * h.record_every.max(1) as f64;
        let expected = if step > 0.0 && h.duration_s.is_finite() {
            (h.duration_s / step).ceil().clamp(1.0, 1e12) as usize + 1
        } else {
            1
        };
        let max_buckets = max_buckets.max(1);
        let bucket = expected.div_ceil(max_buckets);
        let close_expected = if step > 0.0 {
            (CLOSEUP_S / step).ceil() as usize + 1
        } else {
            1
        };
        let close_bucket = close_expected.div_ceil(max_buckets).min(bucket);
        let traj_stride = expected.div_ceil(4 * max_buckets).max(1);
        let mut data = Data {
            protocol: h.protocol.clone(),
            scenario: h.scenario.clone(),
            mode: h.mode.clone(),
            t_end: 0.0,
            vehicles: Vec::new(),
            leader_p: envs(bucket),
            leader_v: envs(bucket),
            leader_traj: Vec::new(),
            tick_intervals_us: Vec::new(),
            faults: Vec::new(),
            ticks: 0,
            truncated: false,
            ended: false,
        };
        let new_vehicle = |i: usize| Vehicle {
            name: h
                .followers
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("V{i}")),
            full: (0..CH_COUNT).map(|_| envs(bucket)).collect(),
            close_x3: envs(close_bucket),
            close_s: envs(close_bucket),
            traj: Vec::new(),
        };
        let mut last_start: Option<(u64, u64)> = None;
        for frame in reader.by_ref() {
            let tick = match frame? {
                Frame::Tick(t) => t,
                Frame::Fault(f) => {
                    data.faults.push(f);
                    continue;
                }
                Frame::End { .. } => {
                    data.ended = true;
                    continue;
                }
                Frame::Header(_) => continue,
            };
            let t = tick.t;
            let keep_traj = data.ticks.is_multiple_of(traj_stride as u64);
            data.ticks += 1;
            data.t_end = t;
            for k in 0..3 {
                data.leader_p[k].push(t, tick.leader_p[k]);
                data.leader_v[k].push(t, tick.leader_v[k]);
            }
            if keep_traj {
                data.leader_traj.push(tick.leader_p);
            }
            if tick.tick_start_ns != 0 {
                if let Some((k0, ns0)) = last_start {
                    if tick.tick > k0 && tick.tick_start_ns >= ns0 {
                        let per_tick = (tick.tick_start_ns - ns0) as f64 / (tick.tick - k0) as f64;
                        data.tick_intervals_us.push(per_tick / 1e3);
                    }
                }
                last_start = Some((tick.tick, tick.tick_start_ns));
            }
            while data.vehicles.len() < tick.vehicles.len() {
                let i = data.vehicles.len();
                data.vehicles.push(new_vehicle(i));
            }
            for (veh, v) in data.vehicles.iter_mut().zip(&tick.vehicles) {
                for (c, ch) in ALL_CH.iter().enumerate() {
                    for (env, x) in veh.full[c].iter_mut().zip(channel(*ch, &tick, v)) {
                        env.push(t, x);
                    }
                }
                if t <= CLOSEUP_S + 1e-9 {
                    for k in 0..3 {
                        veh.close_x3[k].push(t, v.x3[k]);
                        veh.close_s[k].push(t, v.s[k]);
                    }
                }
                if keep_traj && v.p.iter().all(|x| x.is_finite()) {
                    veh.traj.push(v.p);
                }
            }
        }
        data.truncated = reader.truncated();
        let flush = |e: &mut [Envelope; 3]| e.iter_mut().for_each(Envelope::flush);
        flush(&mut data.leader_p);
        flush(&mut data.leader_v);
        for v in &mut data.vehicles {
            v.full.iter_mut().for_each(flush);
            flush(&mut v.close_x3);
            flush(&mut v.close_s);
        }
        Ok(data)
    }

    pub(crate) fn series(&self, i: usize, ch: Ch, axis: usize) -> &[(f64, f64)] {
        let c = ALL_CH.iter().position(|x| *x == ch).unwrap_or(0);
        &self.vehicles[i].full[c][axis].pts
    }

    pub(crate) fn fixed_time(&self) -> bool {
        self.protocol == "fixed-time"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_envelope_keeps_peaks_works() {
        let mut sut = Envelope::new(10);
        for k in 0..1000 {
            let v = if k == 537 {
                40.0
            } else if k == 538 {
                -40.0
            } else {
                (k as f64).sin()
            };
            sut.push(k as f64, v);
        }
        sut.push(1000.0, f64::NAN);
        sut.flush();
        assert!(sut.pts.len() <= 200);
        assert!(sut.pts.contains(&(537.0, 40.0)));
        assert!(sut.pts.contains(&(538.0, -40.0)));
        assert!(sut.pts.windows(2).all(|w| w[0].0 <= w[1].0));
    }
}

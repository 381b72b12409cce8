//! Position-loop consensus laws: the paper's bounded law (Eqs. 16-21) and the fixed-time
//! comparison law of model doc section 5.

use crate::follower::Share;
use crate::laws::{sat_c1, sgn, sig, sigma_with_lambda};
use crate::params::{FixedTimeGains, PositionGains, Readings};
use crate::reentry::SlotOffset;

/// Local consensus errors of Eqs. 16-17 for one follower.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConsensusErrors {
    /// eta_i = sum_j a_ij (X1_i - X1_j) + b_i (X1_i - X1_0).
    pub eta: [f64; 3],
    /// zeta_i = sum_j a_ij (X2_i - X2_j) + b_i (X2_i - X2_0).
    pub zeta: [f64; 3],
    /// In-degree d_i = sum_j a_ij + b_i actually used (neighbours present this tick).
    pub d: f64,
}

impl ConsensusErrors {
    /// Eqs. 16-17 with `a_ij = 1` for every listed neighbour and `b_i = 1` when the leader's
    /// share is given. Terms are summed in the order given (neighbours, then leader), so every
    /// caller computes the same bits.
    pub fn new(own: &Share, neighbours: &[Share], leader: Option<&Share>) -> Self {
        let mut eta = [0.0; 3];
        let mut zeta = [0.0; 3];
        for j in neighbours.iter().chain(leader) {
            for a in 0..3 {
                eta[a] += own.x1[a] - j.x1[a];
                zeta[a] += own.x2[a] - j.x2[a];
            }
        }
        let d = (neighbours.len() + usize::from(leader.is_some())) as f64;
        Self { eta, zeta, d }
    }

    /// `eta / d` and `zeta / d`: the follower's offset from where its in-neighbours' shares
    /// put its slot (a re-entry's offset from its reference); `None` without any share.
    pub fn mean_offset(&self) -> Option<SlotOffset> {
        (self.d > 0.0).then(|| SlotOffset {
            p: self.eta.map(|e| e / self.d),
            v: self.zeta.map(|e| e / self.d),
        })
    }
}

/// Per-axis output of the bounded consensus law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoundedOutput {
    /// Intermediate control u_i (Eq. 20), |u| <= umax.
    pub u: [f64; 3],
    /// Reference speed r_i (Eq. 19), |r| <= m.
    pub r: [f64; 3],
    /// Speed error e_i.
    pub e: [f64; 3],
}

/// The bounded consensus law with speed and input saturation (Eqs. 19-21).
#[derive(Debug, Clone, Copy)]
pub struct BoundedConsensus {
    g: PositionGains,
    readings: Readings,
    /// `g.lambda()`, computed once.
    lambda: f64,
}

impl BoundedConsensus {
    /// The law with gains `g`; `readings` selects P1, P2, P3.
    pub fn new(g: PositionGains, readings: Readings) -> Self {
        Self {
            g,
            readings,
            lambda: g.lambda(),
        }
    }

    /// One evaluation for the consensus errors `ce` and the follower's own `x2`.
    pub fn control(&self, ce: &ConsensusErrors, own_x2: &[f64; 3]) -> BoundedOutput {
        let g = &self.g;
        let lambda = self.lambda;
        let mut out = BoundedOutput::default();
        if ce.d <= 0.0 {
            return out;
        }
        for a in 0..3 {
            // Eq. 19; P1: the proof needs r = -satC1(k eta), the print has +.
            let s = sat_c1(g.k * ce.eta[a], g.m);
            let r = if self.readings.p1.working() { -s } else { s };
            // P2: e = zeta/d - r feeds the neighbours' mean velocity forward; print: X2 - r.
            let e = if self.readings.p2.working() {
                ce.zeta[a] / ce.d - r
            } else {
                own_x2[a] - r
            };
            // Eq. 20 with sigma of Eq. 21; P3: tanh(e/eps) in place of sgn(e).
            let smooth = if self.readings.p3.working() {
                (e / g.eps).tanh()
            } else {
                sgn(e)
            };
            // sigma's lambda = z^gam is the same expression as `lambda`.
            out.u[a] = -(g.umax - g.alpha) * sigma_with_lambda(e, g.z, g.gam, lambda) / lambda
                - g.alpha * smooth;
            out.r[a] = r;
            out.e[a] = e;
        }
        out
    }
}

/// Dual-power fixed-time consensus (model doc section 5), no input limit:
/// `u = -k1 sig(eta)^a - k2 sig(eta)^b - k3 sig(zeta)^(2a/(1+a)) - k4 sig(zeta)^(2b/(1+b))`.
#[derive(Debug, Clone, Copy)]
pub struct FixedTimeConsensus {
    g: FixedTimeGains,
}

impl FixedTimeConsensus {
    /// The law with gains `g`.
    pub fn new(g: FixedTimeGains) -> Self {
        Self { g }
    }

    /// One evaluation for the consensus errors `ce`.
    pub fn control(&self, ce: &ConsensusErrors) -> [f64; 3] {
        let FixedTimeGains { k, a, b } = self.g;
        let mut u = [0.0; 3];
        for i in 0..3 {
            u[i] = -k[0] * sig(ce.eta[i], a)
                - k[1] * sig(ce.eta[i], b)
                - k[2] * sig(ce.zeta[i], 2.0 * a / (1.0 + a))
                - k[3] * sig(ce.zeta[i], 2.0 * b / (1.0 + b));
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn share(x1: f64, x2: f64) -> Share {
        Share {
            x1: [x1; 3],
            x2: [x2; 3],
        }
    }

    #[test]
    fn consensus_errors_sum_neighbours_and_leader_works() {
        let sut =
            ConsensusErrors::new(&share(1.0, 0.5), &[share(0.0, 0.0)], Some(&share(3.0, 1.0)));
        assert_eq!(sut.eta, [-1.0; 3]);
        assert_eq!(sut.zeta, [0.0; 3]);
        assert_eq!(sut.d, 2.0);
    }

    #[test]
    fn bounded_consensus_pushes_towards_the_leader_works() {
        let sut = BoundedConsensus::new(PositionGains::default(), Readings::default());
        let ce = ConsensusErrors::new(&share(0.0, 0.0), &[], Some(&share(5.0, 0.0)));
        let out = sut.control(&ce, &[0.0; 3]);
        assert!(out.u.iter().all(|u| *u > 0.0), "{out:?}");
        assert!(out.r.iter().all(|r| *r > 0.0));
    }

    proptest! {
        #[test]
        fn bounded_consensus_respects_umax_and_m(eta in -100.0f64..100.0, zeta in -50.0f64..50.0, d in 1usize..5) {
            let g = PositionGains::default();
            let sut = BoundedConsensus::new(g, Readings::default());
            let ce = ConsensusErrors { eta: [eta; 3], zeta: [zeta; 3], d: d as f64 };
            let out = sut.control(&ce, &[zeta; 3]);
            for a in 0..3 {
                prop_assert!(out.u[a].abs() <= g.umax + 1e-12);
                prop_assert!(out.r[a].abs() <= g.m + 1e-12);
            }
        }

        #[test]
        fn bounded_consensus_is_odd(eta in -10.0f64..10.0, zeta in -10.0f64..10.0) {
            let sut = BoundedConsensus::new(PositionGains::default(), Readings::default());
            let a = sut.control(&ConsensusErrors { eta: [eta; 3], zeta: [zeta; 3], d: 1.0 }, &[zeta; 3]);
            let b = sut.control(&ConsensusErrors { eta: [-eta; 3], zeta: [-zeta; 3], d: 1.0 }, &[-zeta; 3]);
            prop_assert!((a.u[0] + b.u[0]).abs() < 1e-12);
        }
    }
}

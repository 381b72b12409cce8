//! Han's 2-state nonlinear extended state observer of the position loop (Table 2 gains).

use ptswarm_model::rk4::rk4_step;

use crate::laws::Fal;
use crate::params::EsoGains;

/// Per-axis ESO on the measured X2:
/// `eo = z1 - X2`, `z1' = z2 + a_act - g1 eo`, `z2' = -g2 fal(eo, mu1, delta1)`;
/// `z2` estimates the lumped disturbance dhat_p (drag, wind and -Delta'').
#[derive(Debug, Clone, Copy)]
pub struct HanEso {
    g: EsoGains,
    /// `fal(., mu1, delta1)` with its constant computed once.
    fal: Fal,
    z1: [f64; 3],
    z2: [f64; 3],
}

impl HanEso {
    /// An observer started at `z1 = x2`, `z2 = 0`.
    pub fn new(g: EsoGains, x2: [f64; 3]) -> Self {
        Self {
            g,
            fal: Fal::new(g.mu1, g.delta1),
            z1: x2,
            z2: [0.0; 3],
        }
    }

    /// The disturbance estimate dhat_p = z2.
    pub fn disturbance(&self) -> [f64; 3] {
        self.z2
    }

    /// The speed estimate z1.
    pub fn speed(&self) -> [f64; 3] {
        self.z1
    }

    /// Integrates over one step of `dt` (RK4) with the measured `x2` and the known
    /// acceleration `a_act` held over the step.
    pub fn step(&mut self, dt: f64, x2: [f64; 3], a_act: [f64; 3]) {
        let g = self.g;
        let fal = self.fal;
        for a in 0..3 {
            let next = rk4_step(0.0, dt, &[self.z1[a], self.z2[a]], |_, z| {
                let eo = z[0] - x2[a];
                [z[1] + a_act[a] - g.g1 * eo, -g.g2 * fal.eval(eo)]
            });
            self.z1[a] = next[0];
            self.z2[a] = next[1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn han_eso_recovers_a_constant_disturbance_works() {
        // x2' = a_act + d with d = 0.7 constant; a_act = -0.2.
        let mut sut = HanEso::new(EsoGains::default(), [0.0; 3]);
        let (dt, d, a_act) = (1e-3, 0.7, -0.2);
        let mut x2 = 0.0;
        for _ in 0..3000 {
            sut.step(dt, [x2; 3], [a_act; 3]);
            x2 += (a_act + d) * dt;
        }
        assert!(
            (sut.disturbance()[0] - d).abs() < 0.02,
            "dhat {}",
            sut.disturbance()[0]
        );
    }
}

//! The f64 fields of a [`VehicleRecord`] in one fixed order, shared by the digest, the CSV
//! export and the NaN check of the summary, so that all cover every field and cannot drift apart.

use crate::record::VehicleRecord;

/// Number of f64 values in one [`VehicleRecord`].
pub const VEHICLE_F64_COUNT: usize = 44;

/// CSV column names of the [`vehicle_f64s`] values, units in the names.
pub const VEHICLE_F64_COLUMNS: [&str; VEHICLE_F64_COUNT] = [
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "phi_rad",
    "theta_rad",
    "psi_rad",
    "phi_dot_radps",
    "theta_dot_radps",
    "psi_dot_radps",
    "target_x_m",
    "target_y_m",
    "target_z_m",
    "thrust_N",
    "tau_phi_Nm",
    "tau_theta_Nm",
    "tau_psi_Nm",
    "tau_cmd_phi_Nm",
    "tau_cmd_theta_Nm",
    "tau_cmd_psi_Nm",
    "us_x_mps2",
    "us_y_mps2",
    "us_z_mps2",
    "x2_x_mps",
    "x2_y_mps",
    "x2_z_mps",
    "x3_phi_rad",
    "x3_theta_rad",
    "x3_psi_rad",
    "x4_phi_radps",
    "x4_theta_radps",
    "x4_psi_radps",
    "s_phi_radps",
    "s_theta_radps",
    "s_psi_radps",
    "att_cmd_phi_rad",
    "att_cmd_theta_rad",
    "att_cmd_psi_rad",
    "rotor_w2_1_rad2ps2",
    "rotor_w2_2_rad2ps2",
    "rotor_w2_3_rad2ps2",
    "rotor_w2_4_rad2ps2",
];

/// Every f64 of `v`, in the order of [`VEHICLE_F64_COLUMNS`].
pub fn vehicle_f64s(v: &VehicleRecord) -> [f64; VEHICLE_F64_COUNT] {
    let mut out = [0.0; VEHICLE_F64_COUNT];
    let groups: [&[f64]; 15] = [
        &v.p,
        &v.v,
        &v.theta,
        &v.omega,
        &v.target,
        std::slice::from_ref(&v.thrust),
        &v.tau,
        &v.tau_cmd,
        &v.us,
        &v.x2,
        &v.x3,
        &v.x4,
        &v.s,
        &v.att_cmd,
        &v.rotor_w2,
    ];
    let mut i = 0;
    for g in groups {
        out[i..i + g.len()].copy_from_slice(g);
        i += g.len();
    }
    debug_assert_eq!(i, VEHICLE_F64_COUNT);
    out
}

/// Sets every f64 of `v` from `vals` (the inverse of [`vehicle_f64s`]).
pub fn set_vehicle_f64s(v: &mut VehicleRecord, vals: &[f64; VEHICLE_F64_COUNT]) {
    let mut i = 0;
    let mut take = |dst: &mut [f64]| {
        dst.copy_from_slice(&vals[i..i + dst.len()]);
        i += dst.len();
    };
    take(&mut v.p);
    take(&mut v.v);
    take(&mut v.theta);
    take(&mut v.omega);
    take(&mut v.target);
    take(std::slice::from_mut(&mut v.thrust));
    take(&mut v.tau);
    take(&mut v.tau_cmd);
    take(&mut v.us);
    take(&mut v.x2);
    take(&mut v.x3);
    take(&mut v.x4);
    take(&mut v.s);
    take(&mut v.att_cmd);
    take(&mut v.rotor_w2);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{VehicleStatus, STAGE_COUNT};

    /// Lists every field by name: adding a field to `VehicleRecord` breaks this literal, which
    /// is the reminder to add it to `vehicle_f64s` (and so to the digest and the CSV).
    fn distinct_record() -> VehicleRecord {
        let mut n = 0.0;
        let mut next = || {
            n += 1.0;
            n
        };
        VehicleRecord {
            p: [next(), next(), next()],
            v: [next(), next(), next()],
            theta: [next(), next(), next()],
            omega: [next(), next(), next()],
            target: [next(), next(), next()],
            thrust: next(),
            tau: [next(), next(), next()],
            tau_cmd: [next(), next(), next()],
            us: [next(), next(), next()],
            x2: [next(), next(), next()],
            x3: [next(), next(), next()],
            x4: [next(), next(), next()],
            s: [next(), next(), next()],
            att_cmd: [next(), next(), next()],
            rotor_w2: [next(), next(), next(), next()],
            status: VehicleStatus::Active,
            stamps: [0; STAGE_COUNT],
            share_age: [0; crate::record::SHARE_AGE_SLOTS],
        }
    }

    #[test]
    fn fields_cover_every_f64_once_works() {
        let sut = vehicle_f64s(&distinct_record());
        let expected: Vec<f64> = (1..=VEHICLE_F64_COUNT).map(|i| i as f64).collect();
        assert_eq!(sut.to_vec(), expected);
        let mut back = VehicleRecord::default();
        set_vehicle_f64s(&mut back, &sut);
        assert_eq!(back, distinct_record());
    }
}

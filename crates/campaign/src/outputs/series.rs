//! The time series of one run as a table: the columns of `timeseries.csv`
//! (`tcs simulate --out`, `tcs campaign rerun`) and of the Python binding's
//! DataFrame, with the unit in each name, and the bound on their length.

use tcs_core::Observables;

use tcs_io::limits::MAX_SERIES_SAMPLES;

/// Column names (units in the names), in order.
pub const COLUMNS: [&str; 26] = [
    "t_s",
    "tether_tension_n",
    "bridle1_tension_n",
    "bridle2_tension_n",
    "bridle3_tension_n",
    "bridle4_tension_n",
    "tether_elongation_m",
    "theta_deg",
    "phi_deg",
    "tug_alpha_deg",
    "tug_beta_deg",
    "tug_gamma_deg",
    "target_alpha_deg",
    "target_beta_deg",
    "target_gamma_deg",
    "psi1_deg",
    "psi2_deg",
    "distance_m",
    "tug_mass_kg",
    "a_m",
    "e",
    "perigee_radius_m",
    "thrust_n",
    "tug_torque_x_n_m",
    "tug_torque_y_n_m",
    "tug_torque_z_n_m",
];

/// One sample's values in the order of [`COLUMNS`] (angles in degrees).
pub fn row(o: &Observables) -> [f64; 26] {
    let d = f64::to_degrees;
    [
        o.t_s,
        o.tether_tension_n,
        o.bridle_tension_n[0],
        o.bridle_tension_n[1],
        o.bridle_tension_n[2],
        o.bridle_tension_n[3],
        o.tether_elongation_m,
        d(o.theta_rad),
        d(o.phi_rad),
        d(o.tug_euler_rad[0]),
        d(o.tug_euler_rad[1]),
        d(o.tug_euler_rad[2]),
        d(o.target_euler_rad[0]),
        d(o.target_euler_rad[1]),
        d(o.target_euler_rad[2]),
        d(o.psi1_rad),
        d(o.psi2_rad),
        o.distance_m,
        o.tug_mass_kg,
        o.a_m,
        o.e,
        o.perigee_radius_m,
        o.thrust_n,
        o.tug_control_torque_n_m[0],
        o.tug_control_torque_n_m[1],
        o.tug_control_torque_n_m[2],
    ]
}

/// The sample interval `sample_every_s`: a positive number of seconds, and
/// at most [`MAX_SERIES_SAMPLES`] rows over a run of `duration_s`. The
/// message names the option as `name` (`--sample-every`, `sample_every`).
pub fn check_sample_every(name: &str, sample_every_s: f64, duration_s: f64) -> Result<(), tcs_core::InputError> {
    if !(sample_every_s.is_finite() && sample_every_s > 0.0) {
        return Err(tcs_core::InputError::field(
            name,
            format!("must be a positive number of seconds, got {}", tcs_core::Num(sample_every_s)),
        ));
    }
    let rows = duration_s / sample_every_s;
    if rows.is_nan() || rows > MAX_SERIES_SAMPLES {
        return Err(tcs_core::InputError::field(
            name,
            format!(
                "{} s over a {} s run gives {rows:.3e} rows of timeseries.csv, more than the limit of {MAX_SERIES_SAMPLES:.0} rows (duration / {name})",
                tcs_core::Num(sample_every_s),
                tcs_core::Num(duration_s)
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_every_is_bounded() {
        assert!(check_sample_every("--sample-every", 1.0, 3000.0).is_ok());
        assert!(check_sample_every("--sample-every", 0.003, 3000.0).is_ok());
        let e = check_sample_every("--sample-every", 0.001, 3000.0).unwrap_err().to_string();
        assert!(e.contains("3.000e6 rows") && e.contains("limit of 1000000 rows"), "{e}");
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(check_sample_every("sample_every", bad, 1.0)
                .unwrap_err()
                .to_string()
                .starts_with("sample_every: must be"));
        }
    }
}

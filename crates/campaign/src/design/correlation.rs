//! Correlated dispersions: a Gaussian copula over named dispersed fields.
//!
//! Every dispersion is drawn independently unless the file's `correlation`
//! block names two or more of its dispersed fields and their correlation
//! matrix R (symmetric, unit diagonal, positive definite: a navigation
//! filter's covariance between the tug's angles and rates, a separation
//! event coupling the relative velocity's components). The sampler's
//! independent uniforms u_k of those fields become normal scores
//! z_k = Φ⁻¹(u_k), are correlated by R's Cholesky factor (z′ = L z, so
//! that z′ has correlation R) and mapped back, u′_k = Φ(z′_k), before each
//! field's own quantile: each field keeps its distribution, and the
//! fields' normal scores have correlation R.
//!
//! R is the correlation of the normal scores. For normal dispersions that
//! is the correlation of the values themselves (a covariance Σ gives
//! R_ij = Σ_ij / (σ_i σ_j)); for other distributions the values' Pearson
//! correlation differs somewhat, and their rank (Spearman) correlation is
//! (6/π)·asin(R_ij/2).
//!
//! Every sampler honours it: random, Latin hypercube and Sobol' points are
//! made in the independent coordinates as before and then correlated (a
//! Latin hypercube keeps its stratification in those coordinates, not in
//! the correlated fields); the `grid` sampler, whose points are not
//! random, refuses it. A rare-event study works in the standard normal
//! space directly: its coordinates u are independent, and the values are
//! x_k = F_k⁻¹(Φ((L u)_k)) (the Nataf transform, with R given in normal
//! space so that no integral equation needs solving); its design point and
//! importance factors are in those independent coordinates, taken in the
//! order of `correlation.fields` (the first field's coordinate is its own
//! normal score, the second's the part of its score independent of the
//! first, and so on). A sensitivity study refuses it: Saltelli's
//! estimators of Sobol' indices assume independent inputs, and under
//! dependence none of its first-order or total indices keeps its meaning.
//!
//! The factorisation is nalgebra's Cholesky; what is written here is only
//! the checks of the block (each naming its field) and the map.

use serde::{Deserialize, Serialize};

use super::normal::{normal_cdf, normal_quantile};
use super::spec::{Dim, SamplerKind, SpecError};
use tcs_core::Num;

/// The largest number of correlated fields (a Cholesky factor of
/// 64 × 64 is 32 kB, and no campaign disperses more fields).
pub const MAX_CORRELATED: usize = 64;

/// Symmetry and unit diagonal are checked to this absolute tolerance (a
/// matrix written with 15 significant digits passes).
const SYMMETRY_TOL: f64 = 1e-12;

/// The smallest pivot of the factorisation relative to the diagonal: a
/// matrix closer to singular than this is refused (its draws would hinge on
/// rounding).
const MIN_PIVOT: f64 = 1e-10;

/// The file's `correlation` block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrelationSpec {
    /// Dispersed fields (paths of `dispersions`), in the matrix's order.
    pub fields: Vec<String>,
    /// The correlation of the fields' normal scores, row by row.
    pub matrix: Vec<Vec<f64>>,
}

/// A validated correlation: the sampler dimensions it couples and the
/// Cholesky factor of their matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Correlation {
    /// Index into the campaign's dimensions (`Campaign::dims`) of each
    /// field, in the block's order.
    dims: Vec<usize>,
    /// Lower-triangular factor L (row i holds L[i][0..=i]), R = L Lᵀ.
    l: Vec<Vec<f64>>,
}

fn err(field: impl Into<String>, message: impl Into<String>) -> SpecError {
    SpecError { field: field.into(), message: message.into() }
}

impl Correlation {
    /// Checks the block against the campaign's dimensions and factorises
    /// its matrix. Names the field at fault.
    pub fn new(spec: &CorrelationSpec, dims: &[Dim], sampler: SamplerKind) -> Result<Self, SpecError> {
        if sampler == SamplerKind::Grid {
            return Err(err(
                "correlation",
                "the `grid` sampler's points are not random and cannot be correlated: use random, latin_hypercube or sobol",
            ));
        }
        let n = spec.fields.len();
        if !(2..=MAX_CORRELATED).contains(&n) {
            return Err(err("correlation.fields", format!("needs 2 to {MAX_CORRELATED} fields, got {n}")));
        }
        let mut index = Vec::with_capacity(n);
        for (i, f) in spec.fields.iter().enumerate() {
            let at = format!("correlation.fields[{i}]");
            let Some(k) = dims.iter().position(|d| &d.path == f) else {
                return Err(err(
                    at,
                    format!("`{f}` is not a dispersed field of this file (a `fixed` value has nothing to correlate)"),
                ));
            };
            if matches!(dims[k].dist, super::spec::Distribution::Grid(_)) {
                return Err(err(at, format!("`{f}` is a `grid` dispersion: its values are not drawn")));
            }
            if index.contains(&k) {
                return Err(err(at, format!("`{f}` is named twice")));
            }
            index.push(k);
        }
        let m = &spec.matrix;
        if m.len() != n {
            return Err(err("correlation.matrix", format!("needs {n} rows (one per field), got {}", m.len())));
        }
        for (i, row) in m.iter().enumerate() {
            if row.len() != n {
                return Err(err(format!("correlation.matrix[{i}]"), format!("needs {n} entries, got {}", row.len())));
            }
            for (j, x) in row.iter().enumerate() {
                let at = format!("correlation.matrix[{i}][{j}]");
                if !x.is_finite() {
                    return Err(err(at, format!("must be a finite number, got {}", Num(*x))));
                }
                if i == j && (x - 1.0).abs() > SYMMETRY_TOL {
                    return Err(err(at, format!("a correlation matrix has 1 on its diagonal, got {}", Num(*x))));
                }
                if i != j && !(-1.0 < *x && *x < 1.0) {
                    return Err(err(at, format!("a correlation lies strictly between -1 and 1, got {}", Num(*x))));
                }
                if (x - m[j][i]).abs() > SYMMETRY_TOL {
                    return Err(err(
                        at,
                        format!("the matrix must be symmetric: {} here, {} at [{j}][{i}]", Num(*x), Num(m[j][i])),
                    ));
                }
            }
        }
        let r = nalgebra::DMatrix::from_fn(n, n, |i, j| m[i][j]);
        let not_pd = || {
            err(
                "correlation.matrix",
                "is not positive definite (no set of fields can have these correlations together): check the signs and sizes of the entries",
            )
        };
        let chol = nalgebra::linalg::Cholesky::new(r).ok_or_else(not_pd)?;
        let lm = chol.l();
        if (0..n).any(|i| lm[(i, i)] < MIN_PIVOT.sqrt()) {
            return Err(not_pd());
        }
        let l = (0..n).map(|i| (0..=i).map(|j| lm[(i, j)]).collect()).collect();
        Ok(Self { dims: index, l })
    }

    /// Correlates standard normal coordinates in place: `z` holds one
    /// coordinate per campaign dimension; the correlated ones become L z.
    pub fn correlate_normal(&self, z: &mut [f64]) {
        let scores: Vec<f64> = self.dims.iter().map(|&k| z[k]).collect();
        for (i, &k) in self.dims.iter().enumerate() {
            z[k] = self.l[i].iter().zip(&scores).map(|(a, b)| a * b).sum();
        }
    }

    /// Correlates uniform coordinates in (0, 1) in place through their
    /// normal scores (the Gaussian copula); each stays in (0, 1).
    pub fn correlate_unit(&self, u: &mut [f64]) {
        // Φ rounds to 0 or 1 beyond about ±8.3σ, where the independent
        // draws end too (53-bit uniforms): both ways kept inside (0, 1),
        // so that every score is finite.
        let (lo, hi) = (f64::EPSILON / 4.0, 1.0 - f64::EPSILON / 2.0);
        for &k in &self.dims {
            u[k] = normal_quantile(u[k].clamp(lo, hi));
        }
        self.correlate_normal(u);
        for &k in &self.dims {
            u[k] = normal_cdf(u[k]).clamp(lo, hi);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::spec::{Distribution, NormalSpec};

    fn dims(n: usize) -> Vec<Dim> {
        (0..n)
            .map(|i| Dim {
                path: format!("f{i}"),
                dist: Distribution::Normal(NormalSpec { mean: 0.0, std: 1.0, truncate: None }),
            })
            .collect()
    }

    fn spec(fields: &[&str], matrix: &[&[f64]]) -> CorrelationSpec {
        CorrelationSpec {
            fields: fields.iter().map(|s| s.to_string()).collect(),
            matrix: matrix.iter().map(|r| r.to_vec()).collect(),
        }
    }

    #[test]
    fn factor_reproduces_the_matrix() {
        let r: [&[f64]; 3] = [&[1.0, 0.6, -0.3], &[0.6, 1.0, 0.2], &[-0.3, 0.2, 1.0]];
        let c = Correlation::new(&spec(&["f0", "f2", "f3"], &r), &dims(4), SamplerKind::Random).unwrap();
        assert_eq!(c.dims, vec![0, 2, 3]);
        for (i, row) in r.iter().enumerate() {
            for (j, rij) in row.iter().enumerate() {
                let lij: f64 = (0..=i.min(j)).map(|k| c.l[i][k] * c.l[j][k]).sum();
                assert!((lij - rij).abs() < 1e-15, "({i}, {j}): {lij}");
            }
        }
        // Coordinates outside the block are left alone; a unit vector along
        // the first field's score is its own score.
        let mut z = [1.0, 7.0, 0.0, 0.0];
        c.correlate_normal(&mut z);
        assert_eq!(z[1], 7.0);
        assert!((z[0] - 1.0).abs() < 1e-15 && (z[2] - 0.6).abs() < 1e-15 && (z[3] + 0.3).abs() < 1e-15, "{z:?}");
    }

    #[test]
    fn bad_blocks_name_their_field() {
        let d = dims(3);
        let case = |fields: &[&str], m: &[&[f64]], kind: SamplerKind| {
            Correlation::new(&spec(fields, m), &d, kind).unwrap_err().to_string()
        };
        let ok: [&[f64]; 2] = [&[1.0, 0.5], &[0.5, 1.0]];
        assert!(case(&["f0", "f1"], &ok, SamplerKind::Grid).starts_with("correlation: the `grid` sampler"));
        assert!(case(&["f0"], &[&[1.0]], SamplerKind::Random).contains("correlation.fields: needs 2 to 64"));
        assert!(case(&["f0", "zz"], &ok, SamplerKind::Random).starts_with("correlation.fields[1]: `zz` is not"));
        assert!(case(&["f0", "f0"], &ok, SamplerKind::Random).contains("named twice"));
        assert!(case(&["f0", "f1"], &[&[1.0, 0.5]], SamplerKind::Random).contains("needs 2 rows"));
        assert!(case(&["f0", "f1"], &[&[1.0, 0.5], &[0.5, 0.9]], SamplerKind::Random)
            .starts_with("correlation.matrix[1][1]: a correlation matrix has 1 on its diagonal"));
        assert!(case(&["f0", "f1"], &[&[1.0, 0.5], &[0.4, 1.0]], SamplerKind::Random).contains("must be symmetric"));
        assert!(case(&["f0", "f1"], &[&[1.0, 1.0], &[1.0, 1.0]], SamplerKind::Random).contains("strictly between"));
        // Each pair is a valid correlation, the three together are not.
        let bad: [&[f64]; 3] = [&[1.0, 0.9, -0.9], &[0.9, 1.0, 0.9], &[-0.9, 0.9, 1.0]];
        assert!(case(&["f0", "f1", "f2"], &bad, SamplerKind::Random).contains("is not positive definite"));
    }

    /// Uniforms at the edges of what the samplers draw (and at 0 and 1,
    /// which they never should) stay inside (0, 1) after correlation: a
    /// value of 1 would be an infinite normal value.
    #[test]
    fn far_tails_stay_inside_the_unit_interval() {
        let c = Correlation::new(&spec(&["f0", "f1"], &[&[1.0, 0.99], &[0.99, 1.0]]), &dims(2), SamplerKind::Random)
            .unwrap();
        let edge = f64::EPSILON / 4.0;
        for (a, b) in [(edge, edge), (1.0, 1.0), (1.0 - f64::EPSILON / 2.0, edge), (0.0, 1.0)] {
            let mut u = [a, b];
            c.correlate_unit(&mut u);
            assert!(u.iter().all(|x| *x > 0.0 && *x < 1.0), "{u:?}");
        }
    }
}

//! Adaptive Runge–Kutta integration with dense output, and the root and
//! extremum finders that locate events on it.
//!
//! # Why written here
//! The driver must freeze the cable modes during a step, truncate a step at a
//! located switch and restart from there, and evaluate event functions on
//! the step's interpolant; it also needs the interpolant of the previous
//! step to refine extrema that straddle a step boundary. The Rust ODE crates
//! do not expose that: `ode_solvers` hides its dense output behind sampled
//! output (and its DOP853 has wrong coefficients), `diffsol` targets large
//! implicit systems with heap-allocated vectors. A Dormand–Prince 5(4) pair
//! on nalgebra's stack-allocated `SVector` is ~200 lines and has no
//! allocation in the hot path.
//!
//! # Methods
//! - **RODAS5P** (default; Steinebach, BIT 63 (2023), art. 27): a
//!   Rosenbrock method of order 5 (embedded 4), 8 stages, L-stable and
//!   stiffly accurate, built to keep its order on Prothero–Robinson-type
//!   problems — a stiff component following a smooth manifold, which is
//!   what the 1 kg node does: its velocity relaxes at −c/m_P2 ≈ −300 1/s
//!   when taut, onto a position set by the bodies. A Rosenbrock method needs
//!   the exact Jacobian, so the model supplies ∂f/∂y analytically
//!   (`Model::jacobian`, all rows, checked entry by entry against finite
//!   differences) and a structured solve (positions eliminated, one 12×12
//!   LU per step). The solve's structure leaves out J's r and v columns
//!   (gravity gradient, the orbital frame in the thrust direction and the
//!   attitude hold); their drift along the orbit, J_rv·f_rv, is put into
//!   the stages as a time derivative (`Model::add_orbit_drift`, one
//!   evaluation per step): left out, it set the step of every long run
//!   (Table 3's reorbit at 0.5 N: 22 554 steps → 13 216; with the
//!   attitude hold 103 839 → 13 168). Dense output: Steinebach's
//!   4th-order interpolant.
//!   Default rtol = atol = 5e-8, the node's states weighted 0.01 in the
//!   error norm while every cable is taut (`Tolerance::node_error_weight`).
//!   The default is the loosest tolerance that keeps the **accuracy
//!   contract** (`tcs_campaign::studies::accuracy`, README "Speed"): the
//!   physical extremes within 1e-4 relative (or a unit floor) of DOPRI5 at
//!   1000× tighter tolerance, the deciding margins and risk times within
//!   1e-3, the slack episodes' durations and counts within 1e-2, the
//!   campaign's verdicts and risk probabilities those of the tight
//!   campaign but for runs a perturbation ensemble shows ill-conditioned.
//!   What binds it is the extremes: at 1e-7 S1's bridle tension maximum
//!   and S2's ψ2 maximum leave their 1e-4. The step count follows the
//!   order-5 law, tol^(−1/5), and what sets a step is the method's own
//!   truncation error, not the Jacobian and not one component (the
//!   measurements: `docs/performance.md`).
//! - **DOPRI5** (`tolerance.method = "dopri5"`; Dormand & Prince 1980;
//!   Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.5) with FSAL,
//!   Shampine's 4th-order continuous extension (Hairer's `contd5`),
//!   compensated summation and a PI controller (β = 0.04). Explicit, it is
//!   held by the node's stiff mode to ~11 ms steps whatever the tolerance
//!   (S1: 1.98e6 RHS evaluations), which makes it an independent,
//!   over-accurate reference: `tcs bench` and the convergence test check
//!   the default against it.
//! - **ROS34PW2** (`"ros34pw2"`; Rang & Angermann, BIT 45 (2005) 761–787):
//!   a Rosenbrock-W method of order 3 (any Jacobian keeps the order),
//!   L-stable, with the same Jacobian. Cheaper steps, more of them; at the
//!   default tolerance it misses the 1e-4 self-consistency on S1's steady
//!   tension and on the ψ2 maxima of S2 and S4, so it is an option.
//!
//! What else was tried (an IMEX method, W-methods with partial
//! Jacobians, other controllers and error weights) and what each measured:
//! `docs/performance.md`.
//!
//! Entries of J that cancel by symmetry in the right-hand side but not in
//! J's own sums are flushed (see `Model::jacobian`): they would otherwise
//! seed the target's unstable out-of-plane mode in in-plane cases.
//!
//! All sit behind [`Stepper`]; the driver is generic over it.

use nalgebra::SVector;

/// A right-hand side ẏ = f(t, y), with an optional Jacobian for the
/// linearly implicit methods.
pub trait Rhs<const N: usize> {
    fn eval(&mut self, t: f64, y: &SVector<f64, N>, dy: &mut SVector<f64, N>);

    /// [`Rhs::eval`] at an accepted step's end, where the next step's
    /// Jacobian and the caller's events will look too: a right-hand side
    /// may keep what it computed there. The default is `eval`.
    fn eval_end(&mut self, t: f64, y: &SVector<f64, N>, dy: &mut SVector<f64, N>) {
        self.eval(t, y, dy)
    }

    /// Prepares J ≈ ∂f/∂y at (t, y): a W-method keeps its order with any
    /// J, a Rosenbrock method (RODAS5P) needs the exact one. The default is
    /// J = 0.
    fn jacobian(&mut self, _t: f64, _y: &SVector<f64, N>) {}

    /// Solves (a·I − J) z = x in place for the J of the last `jacobian` call.
    fn solve_shifted(&mut self, a: f64, x: &mut SVector<f64, N>) {
        *x /= a;
    }

    /// ∂f/∂t at (t, y) into `ft`, for a non-autonomous f: the Rosenbrock
    /// methods add γ_i·h·∂f/∂t to each stage (Hairer & Wanner, *Solving
    /// Ordinary Differential Equations II*, IV.7, eq. (7.25)). Returns
    /// false (the default) where there is nothing to add. `f0` = f(t, y):
    /// a right-hand side whose J leaves out a slowly varying coupling may
    /// put its drift J_left·f here (the model's orbit drift,
    /// `Model::add_orbit_drift`), which to leading order in h is what the
    /// left-out columns would have given the stages.
    fn time_derivative(
        &mut self,
        _t: f64,
        _y: &SVector<f64, N>,
        _f0: &SVector<f64, N>,
        _ft: &mut SVector<f64, N>,
    ) -> bool {
        false
    }
}

impl<const N: usize, F: FnMut(f64, &SVector<f64, N>, &mut SVector<f64, N>)> Rhs<N> for F {
    fn eval(&mut self, t: f64, y: &SVector<f64, N>, dy: &mut SVector<f64, N>) {
        self(t, y, dy)
    }
}

/// A continuous extension of one step, valid on [t0, t0 + h].
pub trait DenseOutput<const N: usize> {
    fn t0(&self) -> f64;
    fn t1(&self) -> f64;
    fn eval(&self, t: f64) -> SVector<f64, N>;
}

/// One attempted step.
#[derive(Debug, Clone)]
pub struct Attempt<const N: usize> {
    pub y1: SVector<f64, N>,
    /// Weighted RMS norm of the local error estimate (accept when ≤ 1).
    pub err: f64,
}

/// Work counters, machine-independent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub steps: u64,
    pub rejected: u64,
    pub rhs_evaluations: u64,
    /// Jacobian approximations (and shifted solves' factorisations).
    pub jacobians: u64,
}

impl Counters {
    /// Counts one attempted step.
    pub fn record(&mut self, accepted: bool) {
        if accepted {
            self.steps += 1;
        } else {
            self.rejected += 1;
        }
    }
}

/// An explicit one-step method with error estimate and dense output.
pub trait Stepper<const N: usize> {
    type Dense: DenseOutput<N> + Clone + Default;
    /// Attempts a step of size h from (t, y); fills `dense` when the caller
    /// accepts it (see [`Stepper::accept`]).
    fn attempt(&mut self, f: &mut impl Rhs<N>, t: f64, y: &SVector<f64, N>, h: f64) -> Attempt<N>;
    /// Commits the last attempt: builds its dense output into `dense`
    /// (a method may evaluate f at the step's end for it).
    fn accept(&mut self, f: &mut impl Rhs<N>, dense: &mut Self::Dense);
    /// Forget cached derivatives (after a discontinuity or a state change).
    /// A caller that changes the system itself (the cable modes) must call
    /// it: the first stage f(y0) and the Jacobian at (t, y0) are kept from
    /// one attempt to the next otherwise.
    fn reset(&mut self);
    fn counters(&self) -> Counters;
    fn count_step(&mut self, accepted: bool);
    /// Order used by the step-size controller (the lower one of the pair + 1).
    fn error_order(&self) -> i32;
    /// Per-component weights of the error norm from the next attempt on
    /// (None: all 1). Methods without weights ignore them.
    fn set_error_weights(&mut self, _w: Option<SVector<f64, N>>) {}
}

/// acc += Σ_j coef_j u_j, skipping zero coefficients, each component
/// summed in the order of j. The terms are gathered first and the pass is
/// instantiated per number of terms (at most 8, RODAS5P's stages), on
/// fixed-size arrays: fully unrolled, vectorised over the components, with
/// no bounds checks or slice lengths in the loop (those had been half of
/// its instructions).
fn add_combination<const N: usize>(acc: &mut SVector<f64, N>, coef: &[f64], u: &[SVector<f64, N>]) {
    let zero = [0.0; N];
    let mut cs = [0.0; 8];
    let mut us: [&[f64; N]; 8] = [&zero; 8];
    let mut n = 0;
    for (c, uj) in coef.iter().zip(u) {
        if *c != 0.0 {
            cs[n] = *c;
            us[n] = &uj.data.0[0];
            n += 1;
        }
    }
    let acc = &mut acc.data.0[0];
    match n {
        0 => {}
        1 => combine::<N, 1>(acc, &cs, &us),
        2 => combine::<N, 2>(acc, &cs, &us),
        3 => combine::<N, 3>(acc, &cs, &us),
        4 => combine::<N, 4>(acc, &cs, &us),
        5 => combine::<N, 5>(acc, &cs, &us),
        6 => combine::<N, 6>(acc, &cs, &us),
        7 => combine::<N, 7>(acc, &cs, &us),
        _ => combine::<N, 8>(acc, &cs, &us),
    }
}

/// acc_i += Σ_{j<K} cs_j us_j,i, j in order (see [`add_combination`]).
#[inline(always)]
fn combine<const N: usize, const K: usize>(acc: &mut [f64; N], cs: &[f64; 8], us: &[&[f64; N]; 8]) {
    for i in 0..N {
        let mut s = acc[i];
        for j in 0..K {
            s += cs[j] * us[j][i];
        }
        acc[i] = s;
    }
}

/// Weighted RMS norm of a local error estimate: component i is scaled by
/// atol + rtol·max(|y0_i|, |y1_i|) (Hairer's dopri5 and ros4), and by
/// `w[i]` if given.
fn error_norm<const N: usize>(
    e: &SVector<f64, N>,
    y0: &SVector<f64, N>,
    y1: &SVector<f64, N>,
    rtol: f64,
    atol: f64,
    w: Option<&SVector<f64, N>>,
) -> f64 {
    let mut sum = 0.0;
    for i in 0..N {
        let sc = atol + rtol * y0[i].abs().max(y1[i].abs());
        let r = e[i] / sc * w.map_or(1.0, |w| w[i]);
        sum += r * r;
    }
    (sum / N as f64).sqrt()
}

// Dormand–Prince 5(4) coefficients (Hairer's dopri5.f).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Dense output of a DOPRI5 step (Hairer's `contd5`), 4th order.
#[derive(Debug, Clone)]
pub struct Dopri5Dense<const N: usize> {
    t0: f64,
    h: f64,
    rc: [SVector<f64, N>; 5],
}

impl<const N: usize> Default for Dopri5Dense<N> {
    fn default() -> Self {
        Self { t0: 0.0, h: 0.0, rc: [SVector::zeros(); 5] }
    }
}

impl<const N: usize> DenseOutput<N> for Dopri5Dense<N> {
    fn t0(&self) -> f64 {
        self.t0
    }
    fn t1(&self) -> f64 {
        self.t0 + self.h
    }
    fn eval(&self, t: f64) -> SVector<f64, N> {
        let s = if self.h == 0.0 { 0.0 } else { (t - self.t0) / self.h };
        let s1 = 1.0 - s;
        let [r1, r2, r3, r4, r5] = &self.rc;
        r1 + s * (r2 + s1 * (r3 + s * (r4 + s1 * r5)))
    }
}

/// The Dormand–Prince 5(4) stepper.
#[derive(Debug, Clone)]
pub struct Dopri5<const N: usize> {
    rtol: f64,
    atol: f64,
    k: [SVector<f64, N>; 7],
    /// k[0] holds f(t, y) for the current (t, y).
    fsal_valid: bool,
    t: f64,
    h: f64,
    y0: SVector<f64, N>,
    y1: SVector<f64, N>,
    /// Compensated (Kahan) summation of the increments: the part of the
    /// last accepted increment lost to rounding in y + Δy, carried into the
    /// next step. Positions of 4.2e7 m otherwise random-walk by ~1e-6 m over
    /// 1e5 steps.
    comp: SVector<f64, N>,
    comp_next: SVector<f64, N>,
    counters: Counters,
}

impl<const N: usize> Dopri5<N> {
    pub fn new(rtol: f64, atol: f64) -> Self {
        Self {
            rtol,
            atol,
            k: [SVector::zeros(); 7],
            fsal_valid: false,
            t: 0.0,
            h: 0.0,
            y0: SVector::zeros(),
            y1: SVector::zeros(),
            comp: SVector::zeros(),
            comp_next: SVector::zeros(),
            counters: Counters::default(),
        }
    }
}

impl<const N: usize> Stepper<N> for Dopri5<N> {
    type Dense = Dopri5Dense<N>;

    fn attempt(&mut self, f: &mut impl Rhs<N>, t: f64, y: &SVector<f64, N>, h: f64) -> Attempt<N> {
        if !self.fsal_valid {
            f.eval(t, y, &mut self.k[0]);
            self.counters.rhs_evaluations += 1;
            self.fsal_valid = true;
        }
        let mut ys = SVector::<f64, N>::zeros();
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        ys.copy_from(y);
        ys.axpy(h * A21, k1, 1.0);
        f.eval(t + C2 * h, &ys, k2);
        ys.copy_from(y);
        ys.axpy(h * A31, k1, 1.0);
        ys.axpy(h * A32, k2, 1.0);
        f.eval(t + C3 * h, &ys, k3);
        ys.copy_from(y);
        ys.axpy(h * A41, k1, 1.0);
        ys.axpy(h * A42, k2, 1.0);
        ys.axpy(h * A43, k3, 1.0);
        f.eval(t + C4 * h, &ys, k4);
        ys.copy_from(y);
        ys.axpy(h * A51, k1, 1.0);
        ys.axpy(h * A52, k2, 1.0);
        ys.axpy(h * A53, k3, 1.0);
        ys.axpy(h * A54, k4, 1.0);
        f.eval(t + C5 * h, &ys, k5);
        ys.copy_from(y);
        ys.axpy(h * A61, k1, 1.0);
        ys.axpy(h * A62, k2, 1.0);
        ys.axpy(h * A63, k3, 1.0);
        ys.axpy(h * A64, k4, 1.0);
        ys.axpy(h * A65, k5, 1.0);
        f.eval(t + h, &ys, k6);
        let mut inc = self.comp;
        inc.axpy(h * A71, k1, 1.0);
        inc.axpy(h * A73, k3, 1.0);
        inc.axpy(h * A74, k4, 1.0);
        inc.axpy(h * A75, k5, 1.0);
        inc.axpy(h * A76, k6, 1.0);
        let y1 = y + inc;
        self.comp_next = inc - (y1 - y);
        f.eval(t + h, &y1, k7);
        self.counters.rhs_evaluations += 6;
        let mut e = SVector::<f64, N>::zeros();
        for i in 0..N {
            e[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
        }
        let err = error_norm(&e, y, &y1, self.rtol, self.atol, None);
        self.t = t;
        self.h = h;
        self.y0 = *y;
        self.y1 = y1;
        Attempt { y1, err: if err.is_finite() { err } else { f64::INFINITY } }
    }

    fn accept(&mut self, _f: &mut impl Rhs<N>, dense: &mut Dopri5Dense<N>) {
        let h = self.h;
        let [k1, _k2, k3, k4, k5, k6, k7] = &self.k;
        let ydiff = self.y1 - self.y0;
        let bspl = h * k1 - ydiff;
        dense.t0 = self.t;
        dense.h = h;
        dense.rc[0] = self.y0;
        dense.rc[1] = ydiff;
        dense.rc[2] = bspl;
        dense.rc[3] = ydiff - h * k7 - bspl;
        dense.rc[4] = h * (D1 * k1 + D3 * k3 + D4 * k4 + D5 * k5 + D6 * k6 + D7 * k7);
        // FSAL: f(t + h, y1) is the next step's first stage.
        self.k[0] = self.k[6];
        self.comp = self.comp_next;
    }

    fn reset(&mut self) {
        self.fsal_valid = false;
        self.comp = SVector::zeros();
    }

    fn counters(&self) -> Counters {
        self.counters
    }

    fn count_step(&mut self, accepted: bool) {
        // A rejected attempt leaves k[0] = f(t, y) intact.
        self.counters.record(accepted);
    }

    fn error_order(&self) -> i32 {
        5
    }
}

const Z8: [f64; 8] = [0.0; 8];

/// Pads a row of fewer than 8 coefficients.
const fn row8<const K: usize>(r: [f64; K]) -> [f64; 8] {
    let mut out = [0.0; 8];
    let mut i = 0;
    while i < K {
        out[i] = r[i];
        i += 1;
    }
    out
}

/// A Rosenbrock-W tableau in the transformed ("Rodas") form of Hairer &
/// Wanner (*Solving ODEs II*, §IV.7): with W = I/(γh) − J,
/// `W u_i = f(y + Σ_{j<i} a_ij u_j) + Σ_{j<i} (c_ij/h) u_j`,
/// `y1 = y + Σ b_i u_i`, error `Σ e_i u_i`.
#[derive(Debug, Clone, Copy)]
pub struct RosWTableau {
    pub name: &'static str,
    pub stages: usize,
    pub gamma: f64,
    pub a: [[f64; 8]; 8],
    pub c: [[f64; 8]; 8],
    pub b: [f64; 8],
    pub e: [f64; 8],
    /// Order of the error estimate + 1 (the controller's exponent base).
    pub error_order: i32,
    /// The method's own continuous extension, if it has one:
    /// y(θ) = (1−θ) y0 + θ (y1 + (1−θ)(K1 + θ (K2 + θ K3))), K_r = Σ_i h_ri u_i.
    /// Otherwise cubic Hermite.
    pub dense: Option<[[f64; 8]; 3]>,
}

/// ROS34PW2 (Rang & Angermann, BIT 45 (2005) 761–787): a W-method of order
/// 3 (embedded 2), stiffly accurate, L-stable; order kept for any J.
pub const ROS34PW2: RosWTableau = RosWTableau {
    name: "ros34pw2",
    stages: 4,
    gamma: 0.435866521508459,
    a: [
        Z8,
        row8([2.0]),
        row8([1.4192173174557647, -0.2592322116729697]),
        row8([4.18476048231916, -0.28519201735549593, 2.294280360279042]),
        Z8,
        Z8,
        Z8,
        Z8,
    ],
    c: [
        Z8,
        row8([-4.588560720558084]),
        row8([-4.18476048231916, 0.28519201735549593]),
        row8([-6.368179200128359, -6.795620944466837, 2.8700986043310563]),
        Z8,
        Z8,
        Z8,
        Z8,
    ],
    b: row8([4.1847604823191595, -0.28519201735549565, 2.2942803602790414, 1.0]),
    e: row8([0.2777499476479681, -1.4032398951759992, 1.7726301276675507, 0.5]),
    error_order: 3,
    dense: None,
};

/// RODAS5P (Steinebach, BIT 63 (2023) 27): a Rosenbrock method of order 5
/// (embedded 4), 8 stages, stiffly accurate, L-stable, built to keep its
/// order on Prothero–Robinson problems (a stiff component tracking a smooth
/// manifold, as the node does). Stages 7 and 8 start from the previous
/// stage's argument plus its increment; y1 = Y8 + u8 and the error is u8.
pub const RODAS5P: RosWTableau = {
    let a6 =
        row8([-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256, 0.030198172008377946]);
    let mut a7 = a6;
    a7[5] = 1.0;
    let mut a8 = a7;
    a8[6] = 1.0;
    let mut b = a8;
    b[7] = 1.0;
    RosWTableau {
        name: "rodas5p",
        stages: 8,
        gamma: 0.21193756319429014,
        a: [
            Z8,
            row8([3.0]),
            row8([2.849394379747939, 0.45842242204463923]),
            row8([-6.954028509809101, 2.489845061869568, -10.358996098473584]),
            row8([2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641]),
            a6,
            a7,
            a8,
        ],
        c: [
            Z8,
            row8([-14.155112264123755]),
            row8([-17.97296035885952, -2.859693295451294]),
            row8([147.12150275711716, -1.41221402718213, 71.68940251302358]),
            row8([165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306]),
            row8([24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125, -0.6610691825249471]),
            row8([
                30.91273214028599,
                -3.1208243349937974,
                77.79954646070892,
                34.28646028294783,
                -19.097331116725623,
                -28.087943162872662,
            ]),
            row8([
                37.80277123390563,
                -3.2571969029072276,
                112.26918849496327,
                66.9347231244047,
                -40.06618937091002,
                -54.66780262877968,
                -9.48861652309627,
            ]),
        ],
        b,
        e: row8([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        error_order: 5,
        // Steinebach's 4th-order interpolant.
        dense: Some([
            [
                25.948786856663858,
                -2.5579724845846235,
                10.433815404888879,
                -2.3679251022685204,
                0.524948541321073,
                1.1241088310450404,
                0.4272876194431874,
                -0.17202221070155493,
            ],
            [
                -9.91568850695171,
                -0.9689944594115154,
                3.0438037242978453,
                -24.495224566215796,
                20.176138334709044,
                15.98066361424651,
                -6.789040303419874,
                -6.710236069923372,
            ],
            [
                11.419903575922262,
                2.8879645146136994,
                72.92137995996029,
                80.12511834622643,
                -52.072871366152654,
                -59.78993625266729,
                -0.15582684282751913,
                4.883087185713722,
            ],
        ]),
    }
};

/// Cubic Hermite dense output from the step's end values and derivatives
/// (3rd order, continuous derivative).
#[derive(Debug, Clone)]
pub struct HermiteDense<const N: usize> {
    t0: f64,
    h: f64,
    y0: SVector<f64, N>,
    y1: SVector<f64, N>,
    f0: SVector<f64, N>,
    f1: SVector<f64, N>,
}

impl<const N: usize> Default for HermiteDense<N> {
    fn default() -> Self {
        Self { t0: 0.0, h: 0.0, y0: SVector::zeros(), y1: SVector::zeros(), f0: SVector::zeros(), f1: SVector::zeros() }
    }
}

impl<const N: usize> DenseOutput<N> for HermiteDense<N> {
    fn t0(&self) -> f64 {
        self.t0
    }
    fn t1(&self) -> f64 {
        self.t0 + self.h
    }
    fn eval(&self, t: f64) -> SVector<f64, N> {
        let s = if self.h == 0.0 { 0.0 } else { (t - self.t0) / self.h };
        let s2 = s * s;
        let s3 = s2 * s;
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        self.y0 * h00 + self.f0 * (h10 * self.h) + self.y1 * h01 + self.f1 * (h11 * self.h)
    }
}

/// A Rosenbrock-W stepper (linearly implicit: one shifted solve per stage,
/// no Newton iteration). With a W-method the order holds for any
/// approximation of the Jacobian, so the system may supply only its stiff
/// block (`Rhs::jacobian`). Dense output: cubic Hermite, whose end
/// derivative f(y1) is the next step's first stage.
#[derive(Debug, Clone)]
pub struct RosW<const N: usize> {
    tab: RosWTableau,
    /// Increments of Σ a_ij u_j from stage to stage: row i = a_i − a_{i−1},
    /// row `stages` = b − a_{stages−1} (RODAS5P's last rows differ from the
    /// one before in one entry: stiffly accurate).
    a_step: [[f64; 8]; 9],
    u: [SVector<f64, N>; 8],
    /// Per-component weights of the error norm (None: all 1).
    weights: Option<SVector<f64, N>>,
    rtol: f64,
    atol: f64,
    f0: SVector<f64, N>,
    f0_valid: bool,
    /// The system's Jacobian is the one at (`t`, `y0`).
    jac_valid: bool,
    t: f64,
    h: f64,
    y0: SVector<f64, N>,
    y1: SVector<f64, N>,
    comp: SVector<f64, N>,
    comp_next: SVector<f64, N>,
    counters: Counters,
    /// Stage nodes α_i = Σ_j α_ij and γ_i = Σ_j γ_ij of the untransformed
    /// method, for a non-autonomous right-hand side (see [`RosWTableau::nodes`]).
    alpha: [f64; 8],
    gamma_sum: [f64; 8],
    /// ∂f/∂t at (t, y0), when the right-hand side has one.
    ft: Option<SVector<f64, N>>,
}

impl RosWTableau {
    /// The stage nodes (α_i, γ_i) of the untransformed method from the
    /// transformed coefficients stored here: Γ⁻¹ = diag(1/γ) − C (C the
    /// strictly lower `c`), α = A Γ with A the transformed `a`
    /// (Hairer & Wanner II, IV.7, after (7.25)); α_i and γ_i are the row
    /// sums of α and Γ (Steinebach's c_i and d_i for RODAS5P; tested).
    pub fn nodes(&self) -> ([f64; 8], [f64; 8]) {
        let n = self.stages;
        // Γ, lower triangular, by forward substitution on Γ⁻¹ Γ = I.
        let mut g = [[0.0; 8]; 8];
        for col in 0..n {
            for i in col..n {
                let mut s = if i == col { 1.0 } else { 0.0 };
                for (k, gk) in g.iter().enumerate().take(i).skip(col) {
                    s += self.c[i][k] * gk[col];
                }
                g[i][col] = s * self.gamma;
            }
        }
        let mut alpha = [0.0; 8];
        let mut gamma_sum = [0.0; 8];
        for i in 0..n {
            gamma_sum[i] = g[i][..=i].iter().sum();
            // α_ij = Σ_k A_ik Γ_kj, A strictly lower, Γ lower triangular.
            alpha[i] = (0..i).map(|j| (j..i).map(|k| self.a[i][k] * g[k][j]).sum::<f64>()).sum();
        }
        (alpha, gamma_sum)
    }
}

impl<const N: usize> RosW<N> {
    pub fn new(tab: RosWTableau, rtol: f64, atol: f64) -> Self {
        let mut a_step = [[0.0; 8]; 9];
        for i in 1..=tab.stages {
            let row = if i < tab.stages { tab.a[i] } else { tab.b };
            a_step[i] = std::array::from_fn(|j| row[j] - tab.a[i - 1][j]);
        }
        let (alpha, gamma_sum) = tab.nodes();
        Self {
            alpha,
            gamma_sum,
            ft: None,
            tab,
            a_step,
            u: [SVector::zeros(); 8],
            weights: None,
            rtol,
            atol,
            f0: SVector::zeros(),
            f0_valid: false,
            jac_valid: false,
            t: 0.0,
            h: 0.0,
            y0: SVector::zeros(),
            y1: SVector::zeros(),
            comp: SVector::zeros(),
            comp_next: SVector::zeros(),
            counters: Counters::default(),
        }
    }
}

/// Dense output of [`RosW`]: the method's own continuous
/// extension where it has one, else cubic Hermite.
#[derive(Debug, Clone, Default)]
pub struct RosWDense<const N: usize> {
    pub hermite: HermiteDense<N>,
    pub own: Option<[SVector<f64, N>; 3]>,
}

impl<const N: usize> DenseOutput<N> for RosWDense<N> {
    fn t0(&self) -> f64 {
        self.hermite.t0()
    }
    fn t1(&self) -> f64 {
        self.hermite.t1()
    }
    fn eval(&self, t: f64) -> SVector<f64, N> {
        match &self.own {
            None => self.hermite.eval(t),
            Some([k1, k2, k3]) => {
                let hd = &self.hermite;
                let s = if hd.h == 0.0 { 0.0 } else { (t - hd.t0) / hd.h };
                let s1 = 1.0 - s;
                hd.y0 * s1 + (hd.y1 + (k1 + (k2 + k3 * s) * s) * s1) * s
            }
        }
    }
}

impl<const N: usize> RosW<N> {
    /// Attempts a step (see [`Stepper::attempt`]).
    pub fn step(&mut self, f: &mut impl Rhs<N>, t: f64, y: &SVector<f64, N>, h: f64) -> Attempt<N> {
        if !self.f0_valid {
            f.eval(t, y, &mut self.f0);
            self.counters.rhs_evaluations += 1;
            self.f0_valid = true;
        }
        // A retry after a rejected attempt starts from the same (t, y): its
        // Jacobian is still the right one (only the shift changes).
        if !(self.jac_valid && t == self.t && *y == self.y0) {
            f.jacobian(t, y);
            self.counters.jacobians += 1;
            self.jac_valid = true;
            let mut ft = SVector::<f64, N>::zeros();
            self.ft = f.time_derivative(t, y, &self.f0, &mut ft).then_some(ft);
        }
        let Self { tab, a_step, u, counters, f0, alpha, gamma_sum, ft, .. } = self;
        let inv = 1.0 / (tab.gamma * h);
        let inv_h = 1.0 / h;
        // Σ a_ij u_j, carried from stage to stage by `a_step`.
        let mut dy = SVector::<f64, N>::zeros();
        for i in 0..tab.stages {
            // Stage i is built and solved in place in u[i].
            let (done, rest) = u.split_at_mut(i);
            let ui = &mut rest[0];
            if i == 0 {
                *ui = *f0;
            } else {
                add_combination(&mut dy, &a_step[i][..i], done);
                f.eval(t + alpha[i] * h, &(y + dy), ui);
                counters.rhs_evaluations += 1;
            }
            let c: [f64; 8] = std::array::from_fn(|j| tab.c[i][j] * inv_h);
            add_combination(ui, &c[..i], done);
            if let Some(ft) = ft {
                *ui += *ft * (gamma_sum[i] * h);
            }
            f.solve_shifted(inv, ui);
        }
        let n = tab.stages;
        add_combination(&mut dy, &a_step[n][..n], &u[..n]);
        let mut inc = self.comp;
        inc += dy;
        let mut err = SVector::<f64, N>::zeros();
        add_combination(&mut err, &tab.e[..n], &u[..n]);
        let y1 = y + inc;
        self.comp_next = inc - (y1 - y);
        let e = error_norm(&err, y, &y1, self.rtol, self.atol, self.weights.as_ref());
        self.t = t;
        self.h = h;
        self.y0 = *y;
        self.y1 = y1;
        Attempt { y1, err: if e.is_finite() { e } else { f64::INFINITY } }
    }
}

impl<const N: usize> Stepper<N> for RosW<N> {
    type Dense = RosWDense<N>;

    fn attempt(&mut self, f: &mut impl Rhs<N>, t: f64, y: &SVector<f64, N>, h: f64) -> Attempt<N> {
        self.step(f, t, y, h)
    }

    /// Evaluates f(y1) (the next step's first stage) and builds the
    /// Hermite dense output.
    fn accept(&mut self, f: &mut impl Rhs<N>, dense: &mut RosWDense<N>) {
        let mut f1 = SVector::<f64, N>::zeros();
        f.eval_end(self.t + self.h, &self.y1, &mut f1);
        self.counters.rhs_evaluations += 1;
        dense.hermite = HermiteDense { t0: self.t, h: self.h, y0: self.y0, y1: self.y1, f0: self.f0, f1 };
        dense.own = self.tab.dense.map(|hc| {
            let mut k = [SVector::<f64, N>::zeros(); 3];
            let n = self.tab.stages;
            for (kr, row) in k.iter_mut().zip(hc.iter()) {
                add_combination(kr, &row[..n], &self.u[..n]);
            }
            k
        });
        self.f0 = f1;
        self.f0_valid = true;
        self.jac_valid = false;
        self.comp = self.comp_next;
    }

    fn reset(&mut self) {
        self.f0_valid = false;
        self.jac_valid = false;
        self.comp = SVector::zeros();
    }

    fn counters(&self) -> Counters {
        self.counters
    }

    fn count_step(&mut self, accepted: bool) {
        self.counters.record(accepted);
    }

    fn error_order(&self) -> i32 {
        self.tab.error_order
    }

    fn set_error_weights(&mut self, w: Option<SVector<f64, N>>) {
        self.weights = w;
    }
}

/// PI step-size controller (Hairer's dopri5: β = 0.04, safety 0.9,
/// growth between 0.2 and 10 per step).
#[derive(Debug, Clone)]
pub struct Controller {
    facold: f64,
    expo1: f64,
    beta: f64,
    safety: f64,
    facmin: f64,
    facmax: f64,
}

impl Controller {
    pub fn new(order: i32) -> Self {
        let beta = 0.04;
        Self { facold: 1e-4, expo1: 1.0 / order as f64 - 0.75 * beta, beta, safety: 0.9, facmin: 0.2, facmax: 10.0 }
    }

    /// Next step size after an attempt with error norm `err` of size `h`;
    /// returns (accepted, h_next).
    pub fn next(&mut self, err: f64, h: f64) -> (bool, f64) {
        if !err.is_finite() {
            return (false, h * self.facmin);
        }
        let fac11 = err.powf(self.expo1);
        if err <= 1.0 {
            let fac = fac11 / self.facold.powf(self.beta);
            let fac = (fac / self.safety).clamp(1.0 / self.facmax, 1.0 / self.facmin);
            self.facold = err.max(1e-4);
            (true, h / fac)
        } else {
            let fac = (fac11 / self.safety).min(1.0 / self.facmin);
            (false, h / fac.max(1.0))
        }
    }
}

/// Brent's root finder for a bracket [a, b] with f(a), f(b) of opposite
/// sign (or one zero). Returns the end of the final bracket on b's side, so
/// that the returned point lies where f has b's sign (or is 0), within
/// `tol` of the root.
pub fn brent_root(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, fa: f64, fb: f64, tol: f64) -> f64 {
    // Keep the invariant: sign(f(b_side)) = sign(fb0), sign(f(a_side)) = sign(fa0).
    let sb0 = fb.signum();
    let (mut a, mut b, mut fa, mut fb) = (a, b, fa, fb);
    if fb == 0.0 {
        return b;
    }
    if fa == 0.0 {
        // The root is at a; step just past it towards b.
        return a + (b - a).signum() * tol.min((b - a).abs());
    }
    let mut c = a;
    let mut fc = fa;
    let mut d = b - a;
    let mut e = d;
    for _ in 0..200 {
        if fb.signum() == fc.signum() {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if fc.abs() < fb.abs() {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        let tol1 = 2.0 * f64::EPSILON * b.abs() + 0.5 * tol;
        let xm = 0.5 * (c - b);
        if xm.abs() <= tol1 || fb == 0.0 {
            break;
        }
        if e.abs() >= tol1 && fa.abs() > fb.abs() {
            let s = fb / fa;
            let (mut p, mut q);
            if a == c {
                p = 2.0 * xm * s;
                q = 1.0 - s;
            } else {
                let qq = fa / fc;
                let r = fb / fc;
                p = s * (2.0 * xm * qq * (qq - r) - (b - a) * (r - 1.0));
                q = (qq - 1.0) * (r - 1.0) * (s - 1.0);
            }
            if p > 0.0 {
                q = -q;
            }
            p = p.abs();
            if 2.0 * p < (3.0 * xm * q - (tol1 * q).abs()).min((e * q).abs()) {
                e = d;
                d = p / q;
            } else {
                d = xm;
                e = d;
            }
        } else {
            d = xm;
            e = d;
        }
        a = b;
        fa = fb;
        b += if d.abs() > tol1 { d } else { tol1.copysign(xm) };
        fb = f(b);
    }
    // Return whichever of b, c carries the original b sign.
    if fb.signum() == sb0 || fb == 0.0 {
        b
    } else {
        c
    }
}

/// The maximum of a unimodal f on [a, b] by Brent's method for
/// minimisation (golden-section steps where the parabola through the last
/// three points is not trusted, parabolic ones where it is); returns
/// (t, f(t)) with t within about max(`tol`, √ε·(b − a)) of the maximiser
/// (a smooth peak is flat to rounding over √ε of its scale: no finer t
/// means anything).
///
/// Written here rather than taken from a crate: the event walk needs it on
/// a closure over the step's dense output, with the caller's tolerance and
/// no allocation, and it is forty lines. On a smooth peak it takes about
/// 8–12 evaluations (golden section alone needs 45 for the same
/// 1e-9·(b − a) bracket; near a smooth peak the parabolic steps converge
/// superlinearly).
pub fn brent_max(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, tol: f64) -> (f64, f64) {
    const C: f64 = 0.381_966_011_250_105_1; // (3 − √5)/2
    let (mut a, mut b) = (a.min(b), a.max(b));
    let mut x = a + C * (b - a);
    let (mut w, mut v) = (x, x);
    // Minimise g = −f.
    let mut fx = -f(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e) = (0.0_f64, 0.0_f64);
    let tol = tol.max(f64::EPSILON.sqrt() * (b - a));
    for _ in 0..200 {
        let xm = 0.5 * (a + b);
        let tol1 = 0.5 * tol + 2.0 * f64::EPSILON * x.abs();
        let tol2 = 2.0 * tol1;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let e_old = e;
            e = d;
            if p.abs() < (0.5 * q * e_old).abs() && p > q * (a - x) && p < q * (b - x) {
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = C * e;
        }
        let u = if d.abs() >= tol1 { x + d } else { x + tol1.copysign(d) };
        let fu = -f(u);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    (x, -fx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Integrates y' = f(y) from 0 to t_end with the stepper and controller.
    fn integrate_with<const N: usize, S: Stepper<N>>(
        mut st: S,
        f: &mut impl Rhs<N>,
        y0: SVector<f64, N>,
        t_end: f64,
    ) -> (SVector<f64, N>, Counters, Vec<S::Dense>) {
        let mut ctl = Controller::new(st.error_order());
        let (mut t, mut y, mut h) = (0.0_f64, y0, 1e-3_f64);
        let mut dense = S::Dense::default();
        let mut all = Vec::new();
        while t < t_end {
            h = h.min(t_end - t);
            let a = st.attempt(f, t, &y, h);
            let (ok, hn) = ctl.next(a.err, h);
            st.count_step(ok);
            if ok {
                st.accept(f, &mut dense);
                all.push(dense.clone());
                t += h;
                y = a.y1;
            }
            h = hn;
        }
        (y, st.counters(), all)
    }

    fn integrate<const N: usize>(
        mut f: impl FnMut(f64, &SVector<f64, N>, &mut SVector<f64, N>),
        y0: SVector<f64, N>,
        t_end: f64,
        rtol: f64,
    ) -> (SVector<f64, N>, Counters, Vec<Dopri5Dense<N>>) {
        integrate_with(Dopri5::<N>::new(rtol, rtol), &mut f, y0, t_end)
    }

    /// Prothero–Robinson y' = λ(y − cos τ) − sin τ, τ' = 1 (made autonomous,
    /// as the W-stepper expects), exact y = cos t; J ≈ λ on y only.
    struct Prothero {
        lambda: f64,
    }
    impl Rhs<2> for Prothero {
        fn eval(&mut self, _t: f64, y: &Vector2<f64>, dy: &mut Vector2<f64>) {
            dy[0] = self.lambda * (y[0] - y[1].cos()) - y[1].sin();
            dy[1] = 1.0;
        }
        fn solve_shifted(&mut self, a: f64, x: &mut Vector2<f64>) {
            x[0] /= a - self.lambda;
            x[1] /= a;
        }
    }

    /// The same problem with the full row of ∂f/∂y for y (the IMEX split
    /// needs the coupling column ∂f_0/∂τ = λ sin τ − cos τ too).
    struct ProtheroRow {
        lambda: f64,
        j01: f64,
    }
    impl Rhs<2> for ProtheroRow {
        fn eval(&mut self, _t: f64, y: &Vector2<f64>, dy: &mut Vector2<f64>) {
            dy[0] = self.lambda * (y[0] - y[1].cos()) - y[1].sin();
            dy[1] = 1.0;
        }
        fn jacobian(&mut self, _t: f64, y: &Vector2<f64>) {
            self.j01 = self.lambda * y[1].sin() - y[1].cos();
        }
        fn solve_shifted(&mut self, a: f64, x: &mut Vector2<f64>) {
            x[1] /= a;
            x[0] = (x[0] + self.j01 * x[1]) / (a - self.lambda);
        }
    }

    /// Fixed-step order check: halving h divides the error by 2^p.
    fn observed_order(tab: RosWTableau) -> f64 {
        let mut f = |_t: f64, y: &Vector2<f64>, dy: &mut Vector2<f64>| {
            dy[0] = y[1];
            dy[1] = -y[0] - 0.1 * y[0] * y[0] * y[0];
        };
        type Field<'a> = &'a mut dyn FnMut(f64, &Vector2<f64>, &mut Vector2<f64>);
        let run = |n: usize, f: Field| {
            let mut st = RosW::<2>::new(tab, 1.0, 1.0);
            let mut dense = RosWDense::default();
            let mut y = Vector2::new(1.0, 0.0);
            let h = 2.0 / n as f64;
            let mut g = |t: f64, y: &Vector2<f64>, dy: &mut Vector2<f64>| f(t, y, dy);
            for k in 0..n {
                let a = st.attempt(&mut g, k as f64 * h, &y, h);
                st.accept(&mut g, &mut dense);
                y = a.y1;
            }
            y
        };
        let reference = {
            let (y, _, _) = integrate(&mut f, Vector2::new(1.0, 0.0), 2.0, 1e-13);
            y
        };
        let e1 = (run(40, &mut f) - reference).norm();
        let e2 = (run(80, &mut f) - reference).norm();
        (e1 / e2).log2()
    }

    /// ROS34PW2 is a W-method of order 3 with any J, here J = 0: a wrong
    /// coefficient shows up as a lower order.
    #[test]
    fn rosw_order_with_zero_jacobian() {
        let p2 = observed_order(ROS34PW2);
        assert!((p2 - 3.0).abs() < 0.3, "ros34pw2 order {p2}");
    }

    /// Stiff Prothero–Robinson (λ = −1e4): the W-method follows cos t with
    /// few steps; the explicit method is held to |hλ| < 3.3.
    #[test]
    fn rosw_handles_stiffness() {
        {
            let tab = ROS34PW2;
            let mut f = Prothero { lambda: -1e4 };
            let (y, c, dense) = integrate_with(RosW::<2>::new(tab, 1e-8, 1e-8), &mut f, Vector2::new(1.0, 0.0), 10.0);
            assert!((y[0] - 10f64.cos()).abs() < 1e-6, "{}: {}", tab.name, y[0]);
            assert!(c.steps < 2000, "{}: {} steps", tab.name, c.steps);
            let d = &dense[dense.len() / 2];
            let tm = 0.5 * (d.t0() + d.t1());
            assert!((d.eval(tm)[0] - tm.cos()).abs() < 1e-6);
        }
        let mut g = |t: f64, y: &SVector<f64, 1>, dy: &mut SVector<f64, 1>| dy[0] = -1e4 * (y[0] - t.cos()) - t.sin();
        let (_, c, _) = integrate(&mut g, SVector::<f64, 1>::new(1.0), 10.0, 1e-8);
        assert!(c.steps > 25_000, "explicit steps {}", c.steps);
    }

    /// n fixed RODAS5P steps from t = 0 to `t_end`.
    fn rodas5p_fixed_steps<const N: usize>(
        f: &mut impl Rhs<N>,
        mut y: SVector<f64, N>,
        t_end: f64,
        n: usize,
    ) -> SVector<f64, N> {
        let mut st = RosW::<N>::new(RODAS5P, 1.0, 1.0);
        let mut dense = RosWDense::default();
        let h = t_end / n as f64;
        for k in 0..n {
            let a = st.attempt(f, k as f64 * h, &y, h);
            st.accept(f, &mut dense);
            y = a.y1;
        }
        y
    }

    /// RODAS5P is of order 5 with the exact Jacobian (the full row of
    /// Prothero–Robinson, λ = −1).
    #[test]
    fn rodas5p_order_five() {
        let run = |n: usize| {
            let mut f = ProtheroRow { lambda: -1.0, j01: 0.0 };
            (rodas5p_fixed_steps(&mut f, Vector2::new(1.0, 0.0), 2.0, n)[0] - 2f64.cos()).abs()
        };
        let (e1, e2) = (run(10), run(20));
        let p = (e1 / e2).log2();
        assert!((p - 5.0).abs() < 0.4, "rodas5p order {p} ({e1:e}, {e2:e})");
    }

    /// The stage nodes recovered from the transformed coefficients: for
    /// RODAS5P α_2 = 0.6358126895828704, α_3 = 0.4095798393397535,
    /// α_4 = 0.9769306725060716, γ_1 = γ, γ_2 = −2γ, γ_3 =
    /// −0.3384627126235924, γ_4 = 1.8046452872882734 (Steinebach, BIT 63
    /// (2023) 27), and the stiffly accurate last stages at t + h with
    /// γ_i = 0; ROS34PW2's α = (0, 0.871733043, 0.731579957, 1) (Rang &
    /// Angermann 2005). The order test below checks the rest.
    #[test]
    fn stage_nodes_are_the_published_ones() {
        let (a, g) = RODAS5P.nodes();
        let gam = RODAS5P.gamma;
        let known =
            [(1, 0.6358126895828704), (2, 0.4095798393397535), (3, 0.9769306725060716), (5, 1.0), (6, 1.0), (7, 1.0)];
        for (i, c) in known {
            assert!((a[i] - c).abs() < 1e-12, "alpha[{i}] = {} vs {c}", a[i]);
        }
        assert!((g[0] - gam).abs() < 1e-15 && (g[1] + 2.0 * gam).abs() < 1e-12, "{g:?}");
        assert!((g[2] + 0.3384627126235924).abs() < 1e-12 && (g[3] - 1.8046452872882734).abs() < 1e-12, "{g:?}");
        for gi in &g[5..8] {
            assert!(gi.abs() < 1e-12, "{g:?}");
        }
        let (a, _) = ROS34PW2.nodes();
        for (x, y) in a.iter().zip([0.0, 0.871733043, 0.731579957, 1.0]) {
            assert!((x - y).abs() < 1e-8, "ros34pw2 alpha {x} vs {y}");
        }
    }

    /// Non-autonomous Prothero–Robinson y' = λ(y − cos t) − sin t with t
    /// left out of the state: with the stage nodes and γ_i h ∂f/∂t, RODAS5P
    /// keeps order 5; without ∂f/∂t it falls to about 2.
    #[test]
    fn rodas5p_order_five_non_autonomous() {
        struct Pr {
            lambda: f64,
            with_ft: bool,
        }
        impl Rhs<1> for Pr {
            fn eval(&mut self, t: f64, y: &SVector<f64, 1>, dy: &mut SVector<f64, 1>) {
                dy[0] = self.lambda * (y[0] - t.cos()) - t.sin();
            }
            fn solve_shifted(&mut self, a: f64, x: &mut SVector<f64, 1>) {
                x[0] /= a - self.lambda;
            }
            fn time_derivative(
                &mut self,
                t: f64,
                _y: &SVector<f64, 1>,
                _f0: &SVector<f64, 1>,
                ft: &mut SVector<f64, 1>,
            ) -> bool {
                ft[0] = self.lambda * t.sin() - t.cos();
                self.with_ft
            }
        }
        let run = |n: usize, with_ft: bool| {
            let mut f = Pr { lambda: -1.0, with_ft };
            (rodas5p_fixed_steps(&mut f, SVector::<f64, 1>::new(1.0), 2.0, n)[0] - 2f64.cos()).abs()
        };
        let p = (run(10, true) / run(20, true)).log2();
        assert!((p - 5.0).abs() < 0.4, "rodas5p non-autonomous order {p}");
        let p0 = (run(10, false) / run(20, false)).log2();
        assert!(p0 < 3.0, "without df/dt the order should drop, got {p0}");
    }

    /// RODAS5P's continuous extension is of order 4: the mid-step error on
    /// Prothero–Robinson (exact J, λ = −1) falls by ≥ 2^4.5 when h halves,
    /// and is far below cubic Hermite's.
    #[test]
    fn rodas5p_dense_output_order() {
        let worst_mid = |n: usize, hermite: bool| {
            let mut f = ProtheroRow { lambda: -1.0, j01: 0.0 };
            let mut st = RosW::<2>::new(RODAS5P, 1.0, 1.0);
            let mut dense = RosWDense::default();
            let mut y = Vector2::new(1.0, 0.0);
            let h = 2.0 / n as f64;
            let mut worst = 0.0_f64;
            for k in 0..n {
                let a = st.attempt(&mut f, k as f64 * h, &y, h);
                st.accept(&mut f, &mut dense);
                if hermite {
                    dense.own = None;
                }
                let tm = (k as f64 + 0.5) * h;
                worst = worst.max((dense.eval(tm)[0] - tm.cos()).abs());
                y = a.y1;
            }
            worst
        };
        let (e1, e2) = (worst_mid(10, false), worst_mid(20, false));
        assert!(e1 / e2 > 2f64.powf(4.5), "rodas5p dense: {e1:e} -> {e2:e}");
        assert!(e1 < 0.1 * worst_mid(10, true), "own {e1:e} vs Hermite {:e}", worst_mid(10, true));
    }

    /// Stiff Prothero–Robinson (λ = −1e4) with the exact Jacobian: RODAS5P
    /// follows cos t with few steps and no order reduction (the property
    /// the node needs), where the explicit method needs > 25 000.
    #[test]
    fn rodas5p_handles_stiffness() {
        let mut f = ProtheroRow { lambda: -1e4, j01: 0.0 };
        let (y, c, dense) = integrate_with(RosW::<2>::new(RODAS5P, 1e-8, 1e-8), &mut f, Vector2::new(1.0, 0.0), 10.0);
        eprintln!("rodas5p stiff PR: {} steps, error {:e}", c.steps, y[0] - 10f64.cos());
        // Measured: 60 steps, error 4e-11.
        assert!((y[0] - 10f64.cos()).abs() < 1e-9, "{}", y[0]);
        assert!(c.steps < 150, "{} steps", c.steps);
        let d = &dense[dense.len() / 2];
        let tm = 0.5 * (d.t0() + d.t1());
        assert!((d.eval(tm)[0] - tm.cos()).abs() < 1e-7);
    }

    /// Harmonic oscillator y'' = −y: closed form cos t, −sin t.
    #[test]
    fn harmonic_oscillator_closed_form() {
        let f = |_t: f64, y: &Vector2<f64>, dy: &mut Vector2<f64>| {
            dy[0] = y[1];
            dy[1] = -y[0];
        };
        let t_end = 20.0 * std::f64::consts::PI;
        let (y, c, dense) = integrate(f, Vector2::new(1.0, 0.0), t_end, 1e-10);
        assert!((y[0] - 1.0).abs() < 1e-8 && y[1].abs() < 1e-8, "{y}");
        assert!(c.steps > 100 && c.rhs_evaluations > 6 * c.steps);
        // Dense output between steps is 4th order: check it in mid-step.
        for d in dense.iter().step_by(7) {
            let tm = 0.5 * (d.t0() + d.t1());
            let ym = d.eval(tm);
            assert!((ym[0] - tm.cos()).abs() < 1e-7, "t={tm}");
        }
    }

    /// Kepler orbit, e = 0.5: back at periapsis after one period 2π√(a³/μ).
    #[test]
    fn kepler_period_closed_form() {
        let f = |_t: f64, y: &SVector<f64, 4>, dy: &mut SVector<f64, 4>| {
            let r3 = (y[0] * y[0] + y[1] * y[1]).powf(1.5);
            dy[0] = y[2];
            dy[1] = y[3];
            dy[2] = -y[0] / r3;
            dy[3] = -y[1] / r3;
        };
        let e: f64 = 0.5;
        let y0 = SVector::<f64, 4>::new(1.0 - e, 0.0, 0.0, ((1.0 + e) / (1.0 - e)).sqrt());
        let (y, _, _) = integrate(f, y0, 2.0 * std::f64::consts::PI, 1e-11);
        assert!((y - y0).norm() < 1e-7, "{y}");
    }

    /// Brent locates sin t = 0.5 at π/6 to the requested tolerance.
    #[test]
    fn brent_root_event_time() {
        let g = |t: f64| t.sin() - 0.5;
        let t = brent_root(g, 0.0, 1.0, g(0.0), g(1.0), 1e-13);
        assert!((t - std::f64::consts::FRAC_PI_6).abs() < 1e-12);
        assert!(g(t) >= 0.0, "must return the b side");
    }

    /// Brent's maximiser finds a parabola's peak, and an asymmetric one's
    /// (closed forms: 0.3 and 2; sin on [0, 3] at π/2), in far fewer
    /// evaluations than golden section's 45 for the same bracket, and stays
    /// inside [a, b] on a monotone function (the maximum at an end).
    #[test]
    fn brent_max_finds_peaks() {
        let mut n = 0;
        let (t, v) = brent_max(
            |t: f64| {
                n += 1;
                -(t - 0.3).powi(2) + 2.0
            },
            0.0,
            1.0,
            1e-10,
        );
        // f is flat to rounding within 1e-8 of the peak: t is good to ~1e-8.
        assert!((t - 0.3).abs() < 1e-7 && (v - 2.0).abs() < 1e-14, "{t} {v}");
        assert!(n <= 12, "{n} evaluations");
        let mut n = 0;
        let (t, v) = brent_max(
            |t: f64| {
                n += 1;
                t.sin()
            },
            0.0,
            3.0,
            3e-9,
        );
        assert!((t - std::f64::consts::FRAC_PI_2).abs() < 1e-7 && (v - 1.0).abs() < 1e-14, "{t} {v}");
        assert!(n <= 15, "{n} evaluations");
        let (t, _) = brent_max(|t: f64| t, 2.0, 5.0, 1e-9);
        assert!(t > 5.0 - 1e-6 && t <= 5.0, "{t}");
    }
}

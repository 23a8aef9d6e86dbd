//! Routing self-calibration of cable-driven serial manipulators whose
//! cables run over several links (CDSM paper, papers/cdsm-multi-segment-
//! self-calibration.txt): the cable-routing description [CDSM Sect. 2], the
//! length model [CDSM Eqs. 1-3, 10], the calibration matrix with analytic
//! partial derivatives [CDSM Eqs. 13-16, Appendix B] and the iterative least
//! squares of [CDSM Eqs. 16-18], solved in the subspace the data can see
//! (truncated SVD of the column-scaled matrix). A CDPR is the special case of one segment per cable.

pub mod description;

use nalgebra::{DMatrix, DVector, Matrix4, Vector3, Vector4};

use crate::error::Error;
pub use description::parse_cdsm;

/// Link k's parameters [CDSM Appendix A]: three sub-lengths and two bends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkParams {
    pub lengths: [f64; 3],
    pub angles: [f64; 2],
}

/// Everything the calibration estimates (zeta of [CDSM Eq. 15]), SI units:
/// transmission h [counts/m], initial lengths l0 [m], attachment points
/// [m] (per cable, in their links' frames), link parameters, joint offsets
/// [rad] (true angle = encoder + offset).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub h: Vec<f64>,
    pub l0: Vec<f64>,
    pub points: Vec<Vec<Vector3<f64>>>,
    pub links: Vec<LinkParams>,
    pub joint_offsets: Vec<f64>,
}

/// The routing: for every cable, the link each attachment point is on.
#[derive(Debug, Clone, PartialEq)]
pub struct Cdsm {
    pub name: String,
    pub cable_ids: Vec<u32>,
    pub point_links: Vec<Vec<usize>>,
    pub nominal: Params,
    /// Reference values shipped with the description (the paper's
    /// calibrated columns), if any.
    pub reference: Option<Params>,
}

/// One measured configuration: joint encoders [rad], motor encoders
/// [counts], and optionally the cable tensions [N].
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    pub joints: Vec<f64>,
    pub motors: Vec<f64>,
    pub tensions: Option<Vec<f64>>,
}

impl Params {
    pub fn len(&self) -> usize {
        self.to_vec().len()
    }

    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    pub fn to_vec(&self) -> Vec<f64> {
        let mut v = Vec::new();
        v.extend(&self.h);
        v.extend(&self.l0);
        for c in &self.points {
            for p in c {
                v.extend(p.iter());
            }
        }
        for l in &self.links {
            v.extend(l.lengths);
            v.extend(l.angles);
        }
        v.extend(&self.joint_offsets);
        v
    }

    /// The same layout with values from `v`.
    pub fn with_vec(&self, v: &[f64]) -> Params {
        let mut it = v.iter().copied();
        let mut next = || it.next().expect("a vector of the parameters' length");
        let m = self.h.len();
        let h = (0..m).map(|_| next()).collect();
        let l0 = (0..m).map(|_| next()).collect();
        let points = self
            .points
            .iter()
            .map(|c| {
                c.iter()
                    .map(|_| Vector3::new(next(), next(), next()))
                    .collect()
            })
            .collect();
        let links = self
            .links
            .iter()
            .map(|_| LinkParams {
                lengths: [next(), next(), next()],
                angles: [next(), next()],
            })
            .collect();
        let joint_offsets = (0..self.joint_offsets.len()).map(|_| next()).collect();
        Params {
            h,
            l0,
            points,
            links,
            joint_offsets,
        }
    }
}

impl Cdsm {
    pub fn cables(&self) -> usize {
        self.point_links.len()
    }

    pub fn joints(&self) -> usize {
        self.nominal.links.len()
    }

    /// Parameter names in the order of `Params::to_vec`.
    pub fn parameter_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for id in &self.cable_ids {
            names.push(format!("h[cable {id}]"));
        }
        for id in &self.cable_ids {
            names.push(format!("l0[cable {id}]"));
        }
        for (c, id) in self.cable_ids.iter().enumerate() {
            for (j, &k) in self.point_links[c].iter().enumerate() {
                for axis in ["x", "y", "z"] {
                    names.push(format!("A[cable {id}, point {}, link {k}].{axis}", j + 1));
                }
            }
        }
        for k in 1..=self.joints() {
            for p in ["l1", "l2", "l3", "alpha1", "alpha2"] {
                names.push(format!("link {k}.{p}"));
            }
        }
        for k in 1..=self.joints() {
            names.push(format!("joint {k} offset"));
        }
        names
    }
}

/// Link k's frame in link k-1's [CDSM Appendix A] at joint angle theta, and its
/// derivatives with respect to theta, l1, l2, l3, alpha1, alpha2.
fn link_transform(theta: f64, lp: &LinkParams) -> (Matrix4<f64>, [Matrix4<f64>; 6]) {
    let [l1, l2, l3] = lp.lengths;
    let [a1, a2] = lp.angles;
    let (s0, c0) = theta.sin_cos();
    let (s1, c1) = (theta + a1).sin_cos();
    let (s2, c2) = (theta + a1 + a2).sin_cos();
    let tf = |c: f64, s: f64, tx: f64, tz: f64| {
        Matrix4::new(
            c, 0.0, s, tx, 0.0, 1.0, 0.0, 0.0, -s, 0.0, c, tz, 0.0, 0.0, 0.0, 1.0,
        )
    };
    let t = tf(
        c2,
        s2,
        l1 * s0 + l2 * s1 + l3 * s2,
        l1 * c0 + l2 * c1 + l3 * c2,
    );
    // d/dphi of the rotation, with a translation part and no homogeneous 1.
    let drot = |tx: f64, tz: f64| {
        Matrix4::new(
            -s2, 0.0, c2, tx, 0.0, 0.0, 0.0, 0.0, -c2, 0.0, -s2, tz, 0.0, 0.0, 0.0, 0.0,
        )
    };
    let dtrans = |tx: f64, tz: f64| {
        let mut m = Matrix4::zeros();
        m[(0, 3)] = tx;
        m[(2, 3)] = tz;
        m
    };
    let d = [
        drot(l1 * c0 + l2 * c1 + l3 * c2, -(l1 * s0 + l2 * s1 + l3 * s2)),
        dtrans(s0, c0),
        dtrans(s1, c1),
        dtrans(s2, c2),
        drot(l2 * c1 + l3 * c2, -(l2 * s1 + l3 * s2)),
        drot(l3 * c2, -l3 * s2),
    ];
    (t, d)
}

/// Cable lengths at joint encoder readings `joints` and, with `jacobian`,
/// d l / d zeta (m x u) in the layout of `Params::to_vec`.
pub fn cable_lengths(
    cdsm: &Cdsm,
    params: &Params,
    joints: &[f64],
    jacobian: bool,
) -> (DVector<f64>, Option<DMatrix<f64>>) {
    let m = cdsm.cables();
    let nj = cdsm.joints();
    let u = params.len();
    // Offsets of each block in zeta.
    let off_points = 2 * m;
    let off_links = off_points + 3 * cdsm.point_links.iter().map(Vec::len).sum::<usize>();
    let off_joints = off_links + 5 * nj;
    let tfs: Vec<(Matrix4<f64>, [Matrix4<f64>; 6])> = (0..nj)
        .map(|k| link_transform(joints[k] + params.joint_offsets[k], &params.links[k]))
        .collect();
    let mut lengths = DVector::zeros(m);
    let mut jac = jacobian.then(|| DMatrix::zeros(m, u));
    let mut point_base = off_points;
    for c in 0..m {
        let links = &cdsm.point_links[c];
        let pts = &params.points[c];
        for j in 0..pts.len() - 1 {
            let (ka, kb) = (links[j], links[j + 1]);
            // Frame kb in frame ka: T_{ka+1} ... T_{kb} (links are numbered
            // 1..p, transform k-1 -> k at index k-1).
            let chain: Vec<usize> = (ka..kb).collect();
            let mut t = Matrix4::identity();
            for &k in &chain {
                t *= tfs[k].0;
            }
            let b = Vector4::new(pts[j + 1].x, pts[j + 1].y, pts[j + 1].z, 1.0);
            let seg4 = t * b;
            let seg = Vector3::new(seg4.x - pts[j].x, seg4.y - pts[j].y, seg4.z - pts[j].z);
            let len = seg.norm();
            lengths[c] += len;
            let Some(jac) = jac.as_mut() else { continue };
            let g = seg / len; // d len / d seg
            // Attachment points: d seg / d a = -I, d seg / d b = R.
            let ia = point_base + 3 * j;
            let ib = point_base + 3 * (j + 1);
            let r = t.fixed_view::<3, 3>(0, 0);
            let gb = r.transpose() * g;
            for q in 0..3 {
                jac[(c, ia + q)] -= g[q];
                jac[(c, ib + q)] += gb[q];
            }
            // Link parameters and joint offsets of the links in the chain.
            for (pos, &k) in chain.iter().enumerate() {
                let mut left = Matrix4::identity();
                for &kk in &chain[..pos] {
                    left *= tfs[kk].0;
                }
                let mut right = Matrix4::identity();
                for &kk in &chain[pos + 1..] {
                    right *= tfs[kk].0;
                }
                let rb = right * b;
                for (d, dm) in tfs[k].1.iter().enumerate() {
                    let dseg = left * dm * rb;
                    let dl = g.x * dseg.x + g.y * dseg.y + g.z * dseg.z;
                    let col = if d == 0 {
                        off_joints + k
                    } else {
                        off_links + 5 * k + d - 1
                    };
                    jac[(c, col)] += dl;
                }
            }
        }
        point_base += 3 * pts.len();
    }
    (lengths, jac)
}

/// Motor positions the model predicts ([CDSM Eq. 11] with l0 a parameter):
/// theta_m = h (l - l0) [counts], and d theta_m / d zeta (Y of [CDSM Eq. 15]).
pub fn motor_positions(
    cdsm: &Cdsm,
    params: &Params,
    joints: &[f64],
    jacobian: bool,
) -> (DVector<f64>, Option<DMatrix<f64>>) {
    let m = cdsm.cables();
    let (l, dl) = cable_lengths(cdsm, params, joints, jacobian);
    let motors = DVector::from_iterator(m, (0..m).map(|c| params.h[c] * (l[c] - params.l0[c])));
    let y = dl.map(|mut dl| {
        for c in 0..m {
            let h = params.h[c];
            let mut row = dl.row_mut(c);
            row *= h;
            dl[(c, c)] = l[c] - params.l0[c];
            dl[(c, m + c)] = -h;
        }
        dl
    });
    (motors, y)
}

#[derive(Debug, Clone, Copy)]
pub struct RoutingOptions {
    /// Singular values below this fraction of the largest (column-scaled
    /// matrix) are directions the data cannot see.
    pub rank_tol: f64,
    /// Stop when the scaled update is below this (also when the fit stops
    /// improving).
    pub step_tol: f64,
    pub max_iterations: usize,
    /// A measurement with a tension at or below this is a slack cable [N].
    pub min_tension: f64,
    /// Also estimate each transmission's backlash [m of cable]: the motor
    /// reads h b / 2 behind the cable after a reversal. The direction of
    /// each motor's last motion comes from the measurements' order (a
    /// trajectory, as the paper records).
    pub estimate_backlash: bool,
    /// Standard deviation of the joint encoders' noise [rad]: it moves all
    /// of a pose's motor predictions together, which the standard
    /// deviations account for (0: residuals taken as independent).
    pub joint_sd: f64,
}

impl Default for RoutingOptions {
    fn default() -> Self {
        Self {
            rank_tol: 1e-4,
            step_tol: 1e-10,
            max_iterations: 300,
            min_tension: 0.0,
            estimate_backlash: false,
            joint_sd: 0.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RoutingResult {
    pub estimate: Params,
    /// Backlash per cable [m], when estimated (after the 138-style
    /// parameters in `names`, `std_dev`, `identifiable`, ...).
    pub backlash: Option<Vec<f64>>,
    pub names: Vec<String>,
    /// Per parameter: standard deviation (NaN where not identifiable) and
    /// whether the data determine it (its direction lies in the row space).
    pub std_dev: Vec<f64>,
    pub identifiable: Vec<bool>,
    /// The directions the data cannot see, by parameter name.
    pub unidentifiable_directions: Vec<String>,
    pub rank: usize,
    /// Condition number of the column-scaled matrix on the identifiable subspace.
    pub condition: f64,
    pub iterations: usize,
    /// RMS of measured - predicted motor positions [counts], nominal and final.
    pub rms_before: f64,
    pub rms_after: f64,
    /// Share of each parameter's axis inside the identifiable subspace (1 =
    /// seen alone; the `identifiable` threshold is 0.99).
    pub observability: Vec<f64>,
    /// The identifiable directions (rows, in units of each parameter's
    /// typical deviation), their singular values, and the residual's
    /// standard deviation [counts]: projections of parameter errors onto
    /// these rows are what the data determine.
    pub basis: DMatrix<f64>,
    pub singular_values: Vec<f64>,
    pub typical: Vec<f64>,
    pub noise: f64,
    /// Standard deviation along each row of `basis` (in its units), robust
    /// to errors shared by a pose's residuals.
    pub direction_sd: Vec<f64>,
}

fn residuals(
    cdsm: &Cdsm,
    params: &Params,
    data: &[Measurement],
    jac: bool,
) -> (DVector<f64>, Option<DMatrix<f64>>) {
    let m = cdsm.cables();
    let u = params.len();
    let mut r = DVector::zeros(m * data.len());
    let mut y = jac.then(|| DMatrix::zeros(m * data.len(), u));
    for (p, d) in data.iter().enumerate() {
        let (pred, yp) = motor_positions(cdsm, params, &d.joints, jac);
        for c in 0..m {
            r[m * p + c] = d.motors[c] - pred[c];
        }
        if let (Some(y), Some(yp)) = (y.as_mut(), yp) {
            y.view_mut((m * p, 0), (m, u)).copy_from(&yp);
        }
    }
    (r, y)
}

/// The direction (+1 / -1) of each motor's last motion at each measurement.
fn motion_directions(data: &[Measurement]) -> Vec<Vec<f64>> {
    let m = data.first().map_or(0, |d| d.motors.len());
    let mut last: Vec<Option<f64>> = vec![None; m];
    let mut dirs = vec![vec![1.0; m]; data.len()];
    for p in 1..data.len() {
        for (c, l) in last.iter_mut().enumerate() {
            let d = data[p].motors[c] - data[p - 1].motors[c];
            if d.abs() >= 1.0 {
                *l = Some(d.signum());
            }
            dirs[p][c] = l.unwrap_or(1.0);
        }
    }
    // The first pose moves as the first motion that follows it.
    if data.len() > 1 {
        dirs[0] = dirs[1].clone();
    }
    dirs
}

/// Residuals and Jacobian of the extended unknowns x = [zeta; backlash]
/// (backlash only with `dirs`): predicted motor = h (l - l0) - dir h b / 2.
fn residuals_ext(
    cdsm: &Cdsm,
    x: &[f64],
    dirs: Option<&[Vec<f64>]>,
    data: &[Measurement],
    jac: bool,
) -> (DVector<f64>, Option<DMatrix<f64>>) {
    let u = cdsm.nominal.len();
    let params = cdsm.nominal.with_vec(&x[..u]);
    let (mut r, y) = residuals(cdsm, &params, data, jac);
    let Some(dirs) = dirs else { return (r, y) };
    let m = cdsm.cables();
    let b = &x[u..];
    let mut y = y.map(|y| {
        let mut e = DMatrix::zeros(y.nrows(), u + m);
        e.view_mut((0, 0), (y.nrows(), u)).copy_from(&y);
        e
    });
    for (p, dir) in dirs.iter().enumerate() {
        for c in 0..m {
            let h = params.h[c];
            r[m * p + c] += dir[c] * h * b[c] / 2.0;
            if let Some(y) = y.as_mut() {
                y[(m * p + c, u + c)] = -dir[c] * h / 2.0;
                y[(m * p + c, c)] -= dir[c] * b[c] / 2.0;
            }
        }
    }
    (r, y)
}

/// The singular directions the data see: singular values above `tol` of
/// the largest.
fn identifiable_rows(singular_values: &DVector<f64>, tol: f64) -> Vec<usize> {
    let smax = singular_values.max();
    (0..singular_values.len())
        .filter(|&i| singular_values[i] > tol * smax)
        .collect()
}

/// How far each parameter may plausibly be from nominal (the unit the
/// least squares measures it in): 5 % of h, 5 mm of l0, 2 mm of attachment
/// points and sub-lengths, 1 deg of bends, 0.5 deg of joint offsets.
fn typical_deviations(cdsm: &Cdsm) -> Vec<f64> {
    let p = &cdsm.nominal;
    let mut t = Vec::new();
    t.extend(p.h.iter().map(|h| 0.05 * h));
    t.extend(p.l0.iter().map(|_| 5e-3));
    for c in &p.points {
        t.extend(std::iter::repeat_n(2e-3, 3 * c.len()));
    }
    for _ in &p.links {
        t.extend([2e-3, 2e-3, 2e-3, 1f64.to_radians(), 1f64.to_radians()]);
    }
    t.extend(p.joint_offsets.iter().map(|_| 0.5f64.to_radians()));
    t
}

/// The iterative least squares of [CDSM Eqs. 16-18] from the nominal parameters.
pub fn calibrate_routing(
    cdsm: &Cdsm,
    data: &[Measurement],
    opts: RoutingOptions,
) -> Result<RoutingResult, Error> {
    let m = cdsm.cables();
    let nj = cdsm.joints();
    for (p, d) in data.iter().enumerate() {
        if d.joints.len() != nj || d.motors.len() != m {
            return Err(Error::NotEnoughData(format!(
                "measurement {}: {} joints and {} motors for a robot of {nj} joints and {m} cables",
                p + 1,
                d.joints.len(),
                d.motors.len()
            )));
        }
        if !d.joints.iter().chain(&d.motors).all(|v| v.is_finite()) {
            return Err(Error::NotEnoughData(format!(
                "measurement {} has a value that is not finite",
                p + 1
            )));
        }
        if let Some(t) = &d.tensions
            && let Some(c) = t.iter().position(|&v| v.is_nan() || v <= opts.min_tension)
        {
            return Err(Error::NotEnoughData(format!(
                "measurement {}: cable {} is slack ({} N): every cable must be tensioned",
                p + 1,
                cdsm.cable_ids[c],
                t[c]
            )));
        }
    }
    let mut names = cdsm.parameter_names();
    let base = names.len();
    let mut zeta = cdsm.nominal.to_vec();
    let mut typical = typical_deviations(cdsm);
    let dirs = opts.estimate_backlash.then(|| motion_directions(data));
    if dirs.is_some() {
        for id in &cdsm.cable_ids {
            names.push(format!("backlash[cable {id}]"));
            zeta.push(0.0);
            typical.push(10e-6);
        }
    }
    let u = names.len();
    let (r0, _) = residuals(cdsm, &cdsm.nominal, data, false);
    let rms_before = (r0.norm_squared() / r0.len().max(1) as f64).sqrt();
    let mut iterations = 0;
    let mut lambda = f64::NAN;
    // The identifiable subspace, from the SVD at the nominal values: the
    // iterations stay in it (each a small least squares there); the final
    // SVD at the solution is what is reported.
    let mut basis: Option<DMatrix<f64>> = None;
    let scaled = |y: &DMatrix<f64>| {
        let mut ys = y.clone();
        for (j, t) in typical.iter().enumerate() {
            ys.column_mut(j).scale_mut(*t);
        }
        ys
    };
    loop {
        iterations += 1;
        let (r, y) = residuals_ext(cdsm, &zeta, dirs.as_deref(), data, true);
        // Columns in units of each parameter's expected deviation: a column
        // that is tiny at the nominal values (an out-of-plane coordinate, say)
        // must stay tiny, not be blown up to unit norm.
        let ys = scaled(&y.expect("asked for the matrix"));
        let b = match &basis {
            Some(b) => b.clone(),
            None => {
                let svd = ys.clone().svd(false, true);
                let vt = svd.v_t.expect("V^T");
                let keep = identifiable_rows(&svd.singular_values, opts.rank_tol);
                // A fit needs redundancy: with fewer than two measurements
                // per identifiable combination the data would be matched
                // exactly, noise and all.
                if r.len() < 2 * keep.len().max(1) {
                    return Err(Error::NotEnoughData(format!(
                        "{} motor measurements ({} poses) for {} identifiable parameter combinations: a least-squares fit needs at least twice as many; measure at least {} poses",
                        r.len(),
                        data.len(),
                        keep.len(),
                        (2 * keep.len()).div_ceil(m).max(2 * keep.len().div_ceil(m))
                    )));
                }
                let b = DMatrix::from_fn(keep.len(), u, |a, j| vt[(keep[a], j)]);
                basis = Some(b.clone());
                b
            }
        };
        // Levenberg-Marquardt ([CDSM Eqs. 16-18] with damping) in the subspace:
        // (A + lambda diag A) c = Yr^T r, step = B^T c.
        let yr = &ys * b.transpose();
        let a = yr.transpose() * &yr;
        let g = yr.transpose() * &r;
        if lambda.is_nan() {
            lambda = 1e-3;
        }
        let rss = r.norm_squared();
        let mut improved = false;
        let mut step_norm = 0.0;
        while lambda < 1e12 {
            let mut damped = a.clone();
            for q in 0..a.nrows() {
                damped[(q, q)] += lambda * a[(q, q)];
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 4.0;
                continue;
            };
            let step_s = b.transpose() * chol.solve(&g);
            let trial: Vec<f64> = (0..u).map(|j| zeta[j] + step_s[j] * typical[j]).collect();
            let (rt, _) = residuals_ext(cdsm, &trial, dirs.as_deref(), data, false);
            if rt.norm_squared() < rss {
                improved = (rss - rt.norm_squared()) > 1e-12 * rss;
                zeta = trial;
                step_norm = step_s.norm();
                lambda = (lambda / 10.0).max(1e-12);
                break;
            }
            lambda *= 4.0;
        }
        if !improved || step_norm < opts.step_tol || iterations >= opts.max_iterations {
            break;
        }
    }
    let estimate = cdsm.nominal.with_vec(&zeta[..base]);
    let backlash = dirs.is_some().then(|| zeta[base..].to_vec());
    let (r, y) = residuals_ext(cdsm, &zeta, dirs.as_deref(), data, true);
    let rms_after = (r.norm_squared() / r.len().max(1) as f64).sqrt();
    let ys = scaled(&y.expect("asked for the matrix"));
    let svd = ys.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let keep = identifiable_rows(&svd.singular_values, opts.rank_tol);
    let scale: Vec<f64> = typical.iter().map(|t| 1.0 / t).collect();
    let vt = svd.v_t.as_ref().expect("V^T");
    let rank = keep.len();
    // A parameter is identifiable when its axis lies (99 %) in the row space.
    let in_row_space: Vec<f64> = (0..u)
        .map(|j| keep.iter().map(|&i| vt[(i, j)].powi(2)).sum::<f64>())
        .collect();
    let identifiable: Vec<bool> = (0..u)
        .map(|j| scale[j] > 0.0 && in_row_space[j] > 0.99)
        .collect();
    let dof = (r.len() as f64 - rank as f64).max(1.0);
    let sigma2 = r.norm_squared() / dof;
    // Covariance of the estimate under the measurement model: each pose's
    // motor residuals share its joint encoders' noise, C_p = s_q^2 J_q J_q^T
    // + s_m^2 I (J_q = d motors / d joint readings, the joint offsets'
    // columns); s_q is the encoders' sd (given), s_m^2 what the residuals
    // leave: E[r^T r] = s_q^2 tr((I - H) Q) + s_m^2 tr(I - H), Q = blockdiag
    // J_q J_q^T, H the hat matrix U U^T of the identifiable subspace. Then
    // Cov = V S^-1 (U^T C U) S^-1 V^T; with s_q = 0 the classical
    // sigma^2 (Y^T Y)^+.
    let u_k = DMatrix::from_fn(r.len(), rank, |row, a| {
        svd.u.as_ref().expect("U")[(row, keep[a])]
    });
    let offsets = cdsm.nominal.len() - nj;
    let mut qu = DMatrix::zeros(rank, rank);
    let mut trace_q = 0.0;
    for p in 0..data.len() {
        let jq = DMatrix::from_fn(m, nj, |c, k| {
            ys[(m * p + c, offsets + k)] / typical[offsets + k]
        });
        trace_q += jq.norm_squared();
        let t = jq.transpose() * u_k.rows(m * p, m);
        qu += t.transpose() * t;
    }
    let sq2 = opts.joint_sd.powi(2);
    let sm2 = ((r.norm_squared() - sq2 * (trace_q - qu.trace())) / dof).max(0.0);
    let mut ucu = qu * sq2;
    for a in 0..rank {
        ucu[(a, a)] += sm2;
    }
    let direction_sd: Vec<f64> = (0..rank)
        .map(|a| ucu[(a, a)].sqrt() / svd.singular_values[keep[a]])
        .collect();
    let std_dev: Vec<f64> = (0..u)
        .map(|j| {
            if !identifiable[j] {
                return f64::NAN;
            }
            let w = DVector::from_fn(rank, |a, _| vt[(keep[a], j)] / svd.singular_values[keep[a]]);
            (w.dot(&(&ucu * &w))).sqrt() / scale[j]
        })
        .collect();
    let mut directions = Vec::new();
    for i in 0..vt.nrows() {
        if keep.contains(&i) {
            continue;
        }
        let mut parts: Vec<(f64, usize)> = (0..u)
            .map(|j| (vt[(i, j)], j))
            .filter(|(v, _)| v.abs() > 0.3)
            .collect();
        parts.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
        if !parts.is_empty() {
            directions.push(
                parts
                    .iter()
                    .map(|(v, j)| format!("{:+.2} {}", v, names[*j]))
                    .collect::<Vec<_>>()
                    .join(", "),
            );
        }
    }
    // Parameters no measurement moves at all are a direction of their own.
    for j in 0..u {
        if scale[j] == 0.0 {
            directions.push(format!("+1.00 {}", names[j]));
        }
    }
    let smin = keep
        .iter()
        .map(|&i| svd.singular_values[i])
        .fold(f64::INFINITY, f64::min);
    Ok(RoutingResult {
        estimate,
        backlash,
        names,
        std_dev,
        identifiable,
        unidentifiable_directions: directions,
        rank,
        condition: smax / smin,
        iterations,
        rms_before,
        rms_after,
        observability: in_row_space,
        basis: DMatrix::from_fn(rank, u, |a, j| vt[(keep[a], j)]),
        singular_values: keep.iter().map(|&i| svd.singular_values[i]).collect(),
        typical: typical.clone(),
        noise: sigma2.sqrt(),
        direction_sd,
    })
}

#[cfg(test)]
mod tests;

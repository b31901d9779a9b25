//! The residual blocks, evaluated and accumulated straight into the normal
//! equations (no Jacobian matrix is ever stored).

use nalgebra::SMatrix;

use super::{Cost, FitConfig, Gradient, Hessian, Problem};
use crate::model::{ANGLES, Kinematics, NUM_JOINTS, NUM_PARAMS, Pose, SPARSE_COLUMNS};

/// Offsets within a finger's four angles.
const ABDUCTION: usize = 0;
const MCP: usize = 1;
const PIP: usize = 2;
const DIP: usize = 3;

/// How much a neighbouring pair may cross before `no_crossing` pulls, radians
/// (the fingers' rest directions already fan out by about this much).
const CROSSING_MARGIN: f64 = 0.1;

/// Accumulates ½Σr² and, when asked, JᵀJ and Jᵀr.
struct Accumulator<'a> {
    normal: Option<(&'a mut Hessian, &'a mut Gradient)>,
    strain: f64,
}

impl Accumulator<'_> {
    /// A residual `r` with derivative `d` w.r.t. parameter `i` only.
    fn row1(&mut self, i: usize, d: f64, r: f64) {
        self.strain += 0.5 * r * r;
        if let Some((h, g)) = self.normal.as_mut() {
            h[(i, i)] += d * d;
            g[i] += d * r;
        }
    }

    /// A residual `r` with derivatives `di`, `dj` w.r.t. parameters `i`, `j`.
    fn row2(&mut self, i: usize, di: f64, j: usize, dj: f64, r: f64) {
        self.strain += 0.5 * r * r;
        if let Some((h, g)) = self.normal.as_mut() {
            h[(i, i)] += di * di;
            h[(j, j)] += dj * dj;
            h[(i, j)] += di * dj;
            h[(j, i)] += di * dj;
            g[i] += di * r;
            g[j] += dj * r;
        }
    }
}

/// Angle parameter index of finger `f` (1..=4 for index..little; 0 thumb), slot `k`.
fn angle(f: usize, k: usize) -> usize {
    ANGLES + 4 * f + k
}

/// Evaluates every block at `pose` (whose kinematics `kin` holds) and, with
/// `normal`, overwrites it with the Gauss–Newton normal equations.
pub(super) fn evaluate(
    config: &FitConfig,
    problem: &Problem,
    pose: &Pose,
    kin: &Kinematics,
    mut normal: Option<(&mut Hessian, &mut Gradient)>,
) -> Cost {
    if let Some((h, g)) = normal.as_mut() {
        h.fill(0.0);
        g.fill(0.0);
    }
    let markers = add_markers(
        config,
        problem,
        kin,
        normal.as_mut().map(|(h, g)| (&mut **h, &mut **g)),
    );
    let mut acc = Accumulator {
        normal,
        strain: 0.0,
    };
    add_limits(config, problem, pose, &mut acc);
    add_coupling(config, pose, &mut acc);
    add_stabilisers(config, problem, pose, &mut acc);
    let strain = acc.strain;
    acc.strain = 0.0;
    if let Some(prior) = problem.prior {
        let d = pose.minus(&prior.pose);
        for i in 0..NUM_PARAMS {
            let inv = 1.0 / prior.sigma[i];
            acc.row1(i, inv, d[i] * inv);
        }
    }
    let motion = acc.strain;
    if let Some((h, g)) = acc.normal {
        for i in (0..NUM_PARAMS).filter(|&i| !problem.active[i]) {
            h.row_mut(i).fill(0.0);
            h.column_mut(i).fill(0.0);
            h[(i, i)] = 1.0;
            g[i] = 0.0;
        }
    }
    Cost {
        markers,
        strain,
        motion,
    }
}

fn add_markers(
    config: &FitConfig,
    problem: &Problem,
    kin: &Kinematics,
    mut normal: Option<(&mut Hessian, &mut Gradient)>,
) -> f64 {
    let mut cost = 0.0;
    let inv_sigma = 1.0 / config.marker_sigma_px;
    for j in 0..NUM_JOINTS {
        let w = problem.targets.weight[j];
        if w <= 0.0 {
            continue;
        }
        let scale = w.sqrt() * inv_sigma;
        let (uv, proj) = problem.camera.project_with_jacobian(&kin.markers[j]);
        let r = (uv - problem.targets.uv[j]) * scale;
        let (rho, drho) = config.robust_loss.apply(r.norm_squared());
        cost += 0.5 * rho;
        let Some((h, g)) = normal.as_mut() else {
            continue;
        };
        let (jx, chain) = problem.markers.jacobian(kin, j);
        let jr: SMatrix<f64, 2, SPARSE_COLUMNS> = proj * jx * (scale * drho.sqrt());
        let r = r * drho.sqrt();
        // Straight into the blocks of JᵀJ: global×global, global×chain and
        // chain×chain; the chain×global blocks are mirrored once at the end.
        let jg = jr.fixed_view::<2, 6>(0, 0);
        let mut block = h.fixed_view_mut::<6, 6>(0, 0);
        block += jg.tr_mul(&jg);
        let mut rows = g.fixed_rows_mut::<6>(0);
        rows += jg.tr_mul(&r);
        if let Some(c) = chain {
            let c0 = ANGLES + 4 * c;
            let jc = jr.fixed_view::<2, 4>(0, 6);
            let mut block = h.fixed_view_mut::<6, 4>(0, c0);
            block += jg.tr_mul(&jc);
            let mut block = h.fixed_view_mut::<4, 4>(c0, c0);
            block += jc.tr_mul(&jc);
            let mut rows = g.fixed_rows_mut::<4>(c0);
            rows += jc.tr_mul(&r);
        }
    }
    if let Some((h, _)) = normal.as_mut() {
        for c in 0..5 {
            let c0 = ANGLES + 4 * c;
            let upper = h.fixed_view::<6, 4>(0, c0).transpose();
            h.fixed_view_mut::<4, 6>(c0, 0).copy_from(&upper);
        }
    }
    cost
}

fn add_limits(config: &FitConfig, problem: &Problem, pose: &Pose, acc: &mut Accumulator) {
    let w = config.limit_weight;
    for (i, (&a, l)) in pose
        .angles
        .iter()
        .zip(problem.hand.limits.iter())
        .enumerate()
    {
        let excess = a - a.clamp(l[0], l[1]);
        if excess != 0.0 {
            acc.row1(ANGLES + i, w, w * excess);
        }
    }
}

fn add_coupling(config: &FitConfig, pose: &Pose, acc: &mut Accumulator) {
    let (w, k) = (config.coupling_weight, config.coupling_steepness);
    if w == 0.0 {
        return;
    }
    for f in 1..5 {
        let (pip, dip) = (pose.angles[4 * f + PIP], pose.angles[4 * f + DIP]);
        let e = (k * (dip - pip)).exp();
        acc.row2(
            angle(f, DIP),
            w * k * e,
            angle(f, PIP),
            -w * k * e,
            w * (e - 1.0),
        );
    }
}

fn add_stabilisers(config: &FitConfig, problem: &Problem, pose: &Pose, acc: &mut Accumulator) {
    let s = &config.stabilisers;
    let a = |f: usize, k: usize| pose.angles[4 * f + k];
    // A finger none of whose points beyond the MCP (the thumb's: beyond the
    // CMC) has a marker, and free to bend (held still, the pull would only
    // add a constant that slows the fit's convergence test).
    let hidden = |f: usize| {
        !problem.targets.not_hidden[f]
            && (2..5).all(|k| !problem.targets.has(4 * f + k))
            && [MCP, PIP, DIP].iter().any(|&k| problem.active[angle(f, k)])
    };
    for f in 1..4 {
        if s.mcp_alike > 0.0 {
            let w = s.mcp_alike;
            acc.row2(
                angle(f, MCP),
                w,
                angle(f + 1, MCP),
                -w,
                w * (a(f, MCP) - a(f + 1, MCP)),
            );
        }
        if s.pip_alike > 0.0 {
            let w = s.pip_alike;
            acc.row2(
                angle(f, PIP),
                w,
                angle(f + 1, PIP),
                -w,
                w * (a(f, PIP) - a(f + 1, PIP)),
            );
        }
        let gap = a(f, ABDUCTION) - a(f + 1, ABDUCTION) + CROSSING_MARGIN;
        if s.no_crossing > 0.0 && gap < 0.0 {
            let w = s.no_crossing;
            acc.row2(angle(f, ABDUCTION), w, angle(f + 1, ABDUCTION), -w, w * gap);
        }
    }
    for f in 1..5 {
        if s.mcp_pip > 0.0 {
            let w = s.mcp_pip;
            acc.row2(
                angle(f, MCP),
                w,
                angle(f, PIP),
                -w,
                w * (a(f, MCP) - a(f, PIP)),
            );
        }
        if s.dip_two_thirds_pip > 0.0 {
            let w = s.dip_two_thirds_pip;
            let r = w * (a(f, DIP) - 2.0 / 3.0 * a(f, PIP));
            acc.row2(angle(f, DIP), w, angle(f, PIP), -w * 2.0 / 3.0, r);
        }
    }
    if s.hidden_curl > 0.0 {
        // The thumb's last three angles (CMC flexion, MCP, IP) sit where a
        // finger's MCP, PIP and DIP do.
        for f in (0..5).filter(|&f| hidden(f)) {
            let targets = if f == 0 {
                s.hidden_thumb_target
            } else {
                s.hidden_curl_target
            };
            let w = s.hidden_curl;
            for (k, target) in [MCP, PIP, DIP].into_iter().zip(targets) {
                acc.row1(angle(f, k), w, w * (a(f, k) - target));
            }
        }
    }
}

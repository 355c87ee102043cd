//! Evaluation of generated units against real held-out units, and the baselines.
//!
//! Every set is flat `[N * 56]` radians. Metrics (all on raw radians, the same units for
//! every method so the columns compare):
//! - Fréchet distance of the 56-d Gaussians fitted to each set (as FID, on joint values).
//! - MMD² (unbiased) with an RBF kernel whose bandwidth is the median pairwise distance of
//!   the real units (training and held-out), fixed for every method.
//! - Diversity: mean pairwise distance within the set.
//! - Memorisation: median distance of each unit to its nearest training unit; real
//!   held-out units give the reference (a generator that copies is far below it).
//! - Jerk (third difference x rate³, rad/s³, mean absolute) inside units and at the
//!   junctions when units are played one after another, as the sink does.
//! - Share of values outside Pepper's limits.
//!
//! Linear algebra (covariances, symmetric square roots, eigenvalues) is faer's, in f64.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par, Side};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use gesticulate_runtime::pepper::{PepperJoint, PEPPER_JOINTS};
use gesticulate_runtime::{UNIT_POSES, UNIT_VALUES};

const D: usize = UNIT_VALUES;

fn rows(set: &[f32]) -> impl Iterator<Item = &[f32]> {
    set.chunks_exact(D)
}

fn count(set: &[f32]) -> usize {
    set.len() / D
}

fn distance(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = (*x - *y) as f64;
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// Mean and covariance (divided by n - 1) of a set.
pub fn mean_covariance(set: &[f32]) -> (Vec<f64>, Mat<f64>) {
    let n = count(set);
    let mut mean = vec![0.0; D];
    for r in rows(set) {
        for (m, v) in mean.iter_mut().zip(r) {
            *m += *v as f64 / n as f64;
        }
    }
    let centred = Mat::from_fn(n, D, |i, j| set[i * D + j] as f64 - mean[j]);
    let mut cov = Mat::zeros(D, D);
    let denom = (n.max(2) - 1) as f64;
    matmul(
        cov.as_mut(),
        Accum::Replace,
        centred.transpose(),
        centred.as_ref(),
        1.0 / denom,
        Par::Seq,
    );
    (mean, cov)
}

/// The symmetric square root of a positive semi-definite matrix (negative eigenvalues
/// from rounding are taken as zero). Fails only when the eigen-decomposition does not
/// converge, which takes non-finite values.
pub fn sqrt_psd(matrix: MatRef<'_, f64>) -> Result<Mat<f64>, faer::linalg::evd::EvdError> {
    let eigen = matrix.self_adjoint_eigen(Side::Lower)?;
    let (vectors, values) = (eigen.U(), eigen.S().column_vector());
    let scaled = Mat::from_fn(matrix.nrows(), matrix.ncols(), |i, k| {
        vectors[(i, k)] * values[k].max(0.0).sqrt()
    });
    Ok(scaled * vectors.transpose())
}

/// `tr((S1^½ S2 S1^½)^½)`, the cross term of the Fréchet distance.
fn trace_root_product(
    s1: MatRef<'_, f64>,
    s2: MatRef<'_, f64>,
) -> Result<f64, faer::linalg::evd::EvdError> {
    let root = sqrt_psd(s1)?;
    let middle = &root * s2 * &root;
    // Symmetrise against rounding before the eigen-decomposition.
    let sym = Mat::from_fn(middle.nrows(), middle.ncols(), |i, j| {
        0.5 * (middle[(i, j)] + middle[(j, i)])
    });
    let values = sym.self_adjoint_eigenvalues(Side::Lower)?;
    Ok(values.iter().map(|v| v.max(0.0).sqrt()).sum())
}

/// Fréchet distance between two Gaussians of any dimension:
/// `|m1 - m2|² + tr(S1 + S2 - 2 (S1^½ S2 S1^½)^½)`; NaN when the covariances hold
/// non-finite values (the eigen-decomposition does not converge).
pub fn frechet_distance_of_gaussians(
    m1: &[f64],
    s1: MatRef<'_, f64>,
    m2: &[f64],
    s2: MatRef<'_, f64>,
) -> f64 {
    let mean_term: f64 = m1.iter().zip(m2).map(|(x, y)| (x - y) * (x - y)).sum();
    let Ok(trace_root) = trace_root_product(s1, s2) else {
        return f64::NAN;
    };
    let trace = |s: MatRef<'_, f64>| s.diagonal().column_vector().iter().sum::<f64>();
    (mean_term + trace(s1) + trace(s2) - 2.0 * trace_root).max(0.0)
}

/// Fréchet distance between the Gaussians fitted to two sets.
pub fn frechet_distance(a: &[f32], b: &[f32]) -> f64 {
    let (ma, sa) = mean_covariance(a);
    let (mb, sb) = mean_covariance(b);
    frechet_distance_of_gaussians(&ma, sa.as_ref(), &mb, sb.as_ref())
}

/// Median of all pairwise distances of a set (subsampled to at most 1000 units).
pub fn median_pairwise_distance(set: &[f32]) -> f64 {
    let n = count(set).min(1000);
    let step = (count(set) / n.max(1)).max(1);
    let pick: Vec<&[f32]> = rows(set).step_by(step).take(n).collect();
    let mut d: Vec<f64> = Vec::new();
    for i in 0..pick.len() {
        for j in i + 1..pick.len() {
            d.push(distance(pick[i], pick[j]));
        }
    }
    if d.is_empty() {
        return 1.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Unbiased MMD² with `k(x, y) = exp(-|x - y|² / (2 bandwidth²))`.
pub fn mmd2(a: &[f32], b: &[f32], bandwidth: f64) -> f64 {
    let gamma = 1.0 / (2.0 * bandwidth * bandwidth);
    let k = |x: &[f32], y: &[f32]| {
        let d = distance(x, y);
        (-gamma * d * d).exp()
    };
    let within = |s: &[f32]| {
        let r: Vec<&[f32]> = rows(s).collect();
        let n = r.len();
        let mut sum = 0.0;
        for i in 0..n {
            for j in i + 1..n {
                sum += 2.0 * k(r[i], r[j]);
            }
        }
        sum / (n * (n.max(2) - 1)) as f64
    };
    let ra: Vec<&[f32]> = rows(a).collect();
    let rb: Vec<&[f32]> = rows(b).collect();
    let mut cross = 0.0;
    for x in &ra {
        for y in &rb {
            cross += k(x, y);
        }
    }
    within(a) + within(b) - 2.0 * cross / (ra.len() * rb.len()).max(1) as f64
}

/// Mean pairwise distance within a set.
pub fn diversity(set: &[f32]) -> f64 {
    let r: Vec<&[f32]> = rows(set).collect();
    let mut sum = 0.0;
    let mut pairs = 0usize;
    for i in 0..r.len() {
        for j in i + 1..r.len() {
            sum += distance(r[i], r[j]);
            pairs += 1;
        }
    }
    sum / pairs.max(1) as f64
}

/// Distance of each unit of `set` to its nearest unit of `reference`.
pub fn nearest_distances(set: &[f32], reference: &[f32]) -> Vec<f64> {
    rows(set)
        .map(|x| {
            rows(reference)
                .map(|y| distance(x, y))
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Joints whose jerk is measured: all but the hands, whose opening the retargeter draws
/// at random each frame (so their jerk says nothing about the motion).
const JERK_JOINTS: [usize; 12] = [0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11, 12];

/// Mean absolute jerk (rad/s³) of units played one after another, split into the
/// third-difference windows lying inside one unit and those crossing a junction.
pub fn jerk(set: &[f32], pose_rate: f64) -> (f64, f64) {
    let poses: Vec<&[f32]> = set.chunks_exact(PEPPER_JOINTS).collect();
    let (mut inside, mut n_inside, mut junction, mut n_junction) = (0.0, 0, 0.0, 0);
    let rate3 = pose_rate * pose_rate * pose_rate;
    for start in 0..poses.len().saturating_sub(3) {
        let w = &poses[start..start + 4];
        let mut sum = 0.0;
        for j in JERK_JOINTS {
            let third =
                w[3][j] as f64 - 3.0 * w[2][j] as f64 + 3.0 * w[1][j] as f64 - w[0][j] as f64;
            sum += third.abs() * rate3;
        }
        let mean = sum / JERK_JOINTS.len() as f64;
        if start % UNIT_POSES == 0 {
            inside += mean;
            n_inside += 1;
        } else {
            junction += mean;
            n_junction += 1;
        }
    }
    (
        inside / n_inside.max(1) as f64,
        junction / n_junction.max(1) as f64,
    )
}

/// Share of values outside Pepper's joint limits.
pub fn outside_limits(set: &[f32]) -> f64 {
    let outside = set
        .iter()
        .enumerate()
        .filter(|(i, v)| {
            let l = PepperJoint::ALL[i % PEPPER_JOINTS].limit();
            **v < l.lower - 1e-6 || **v > l.upper + 1e-6
        })
        .count();
    outside as f64 / set.len().max(1) as f64
}

/// The "random concatenation" baseline (what the paper replaced): training units drawn
/// at random.
pub fn random_training_units(train: &[f32], n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n * D);
    for _ in 0..n {
        let i = rng.random_range(0..count(train));
        out.extend_from_slice(&train[i * D..(i + 1) * D]);
    }
    out
}

/// Samples of a Gaussian fitted to the training units (NaN if their covariance holds
/// non-finite values, which `dataset::read_units` refuses).
pub fn gaussian_units(train: &[f32], n: usize, seed: u64) -> Vec<f32> {
    let (mean, cov) = mean_covariance(train);
    let root = sqrt_psd(cov.as_ref()).unwrap_or_else(|_| Mat::full(D, D, f64::NAN));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n * D);
    let mut z = [0.0f64; D];
    for _ in 0..n {
        for v in z.iter_mut() {
            // Box-Muller.
            let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
            *v = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        }
        for i in 0..D {
            let x: f64 = mean[i] + (0..D).map(|k| root[(i, k)] * z[k]).sum::<f64>();
            out.push(x as f32);
        }
    }
    out
}

/// One row of the evaluation table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Scores {
    pub method: String,
    pub units: usize,
    pub frechet: f64,
    pub mmd2: f64,
    /// MMD² against the training units: how well the distribution was learned, apart
    /// from the shift between the start and the end of the recordings.
    pub mmd2_train: f64,
    pub diversity: f64,
    /// Median distance to the nearest training unit.
    pub nearest_train: f64,
    /// Share of units within 1e-3 rad (RMS over the 56 values) of a training unit.
    pub copies: f64,
    pub jerk_inside: f64,
    pub jerk_junction: f64,
    pub outside_limits: f64,
}

/// Scores one set against the held-out units.
pub fn score(
    method: &str,
    set: &[f32],
    train: &[f32],
    holdout: &[f32],
    bandwidth: f64,
    pose_rate: f64,
) -> Scores {
    let nearest = nearest_distances(set, train);
    let copy_threshold = 1e-3 * (D as f64).sqrt();
    let copies = nearest.iter().filter(|d| **d < copy_threshold).count() as f64
        / nearest.len().max(1) as f64;
    let (jerk_inside, jerk_junction) = jerk(set, pose_rate);
    Scores {
        method: method.into(),
        units: count(set),
        frechet: frechet_distance(set, holdout),
        mmd2: mmd2(set, holdout, bandwidth),
        mmd2_train: mmd2(set, train, bandwidth),
        diversity: diversity(set),
        nearest_train: median(nearest),
        copies,
        jerk_inside,
        jerk_junction,
        outside_limits: outside_limits(set),
    }
}

/// The table as text, one row a method.
pub fn format_table(rows: &[Scores]) -> String {
    let mut out = format!(
        "| {:<29} | {:>5} | {:>8} | {:>8} | {:>9} | {:>9} | {:>11} | {:>6} | {:>10} | {:>10} | {:>8} |\n",
        "method",
        "units",
        "Fréchet",
        "MMD²",
        "MMD² trn",
        "diversity",
        "nearest trn",
        "copies",
        "jerk in",
        "jerk junc",
        "outside"
    );
    out.push_str(&format!(
        "|{:-<31}|{:->7}|{:->10}|{:->10}|{:->10}|{:->11}|{:->13}|{:->8}|{:->12}|{:->12}|{:->10}|\n",
        "", "", "", "", "", "", "", "", "", "", ""
    ));
    for r in rows {
        out.push_str(&format!(
            "| {:<29} | {:>5} | {:>8.4} | {:>8.5} | {:>8.5} | {:>9.4} | {:>11.4} | {:>5.1}% | {:>10.1} | {:>10.1} | {:>7.3}% |\n",
            r.method,
            r.units,
            r.frechet,
            r.mmd2,
            r.mmd2_train,
            r.diversity,
            r.nearest_train,
            100.0 * r.copies,
            r.jerk_inside,
            r.jerk_junction,
            100.0 * r.outside_limits
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gaussian_set(n: usize, shift: f32, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n * D)
            .map(|i| {
                let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                0.1 * z as f32 + shift + 0.01 * (i % D) as f32
            })
            .collect()
    }

    #[test]
    fn square_root_squares_back_to_the_matrix() {
        let n = 5;
        let m = Mat::from_fn(n, n, |i, j| {
            1.0 / (1 + i + j) as f64 + if i == j { 1.0 } else { 0.0 }
        });
        let root = sqrt_psd(m.as_ref()).unwrap();
        let back = &root * &root;
        for i in 0..n {
            for j in 0..n {
                assert!((back[(i, j)] - m[(i, j)]).abs() < 1e-9, "{i} {j}");
                assert!(
                    (root[(i, j)] - root[(j, i)]).abs() < 1e-12,
                    "symmetric root"
                );
            }
        }
    }

    /// 2 x 2 Gaussians whose covariances do not commute, against the closed form
    /// `tr (S1^½ S2 S1^½)^½ = sqrt(tr(S1 S2) + 2 sqrt(det S1 det S2))` (a 2 x 2 matrix M
    /// with eigenvalues a, b has `(sqrt a + sqrt b)² = tr M + 2 sqrt(det M)`).
    #[test]
    fn frechet_of_non_commuting_gaussians_matches_the_closed_form() {
        let s1 = faer::mat![[2.0, 0.6], [0.6, 1.0f64]];
        let s2 = faer::mat![[0.5, -0.3], [-0.3, 1.5f64]];
        let (m1, m2) = ([0.1, -0.2], [0.4, 0.2]);
        let det = |s: &Mat<f64>| s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
        let product = &s1 * &s2;
        let trace_root =
            (product[(0, 0)] + product[(1, 1)] + 2.0 * (det(&s1) * det(&s2)).sqrt()).sqrt();
        let want = 0.3f64.powi(2) + 0.4f64.powi(2) + 3.0 + 2.0 - 2.0 * trace_root;
        let got = frechet_distance_of_gaussians(&m1, s1.as_ref(), &m2, s2.as_ref());
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        // Symmetric in its arguments, and 0 for one Gaussian against itself.
        let back = frechet_distance_of_gaussians(&m2, s2.as_ref(), &m1, s1.as_ref());
        assert!((back - want).abs() < 1e-12, "{back} vs {want}");
        assert!(frechet_distance_of_gaussians(&m1, s1.as_ref(), &m1, s1.as_ref()) < 1e-12);
    }

    #[test]
    fn frechet_of_a_scaled_set_is_the_scaled_trace() {
        // Scaling a set about its mean by c scales its covariance by c²: the distance is
        // (1 - c)² tr(S), whatever the correlations in S.
        let a = mixed(&gaussian_set(300, 0.1, 7));
        let (mean, cov) = mean_covariance(&a);
        let c = 0.6f32;
        let scaled: Vec<f32> = a
            .iter()
            .enumerate()
            .map(|(i, v)| mean[i % D] as f32 + c * (v - mean[i % D] as f32))
            .collect();
        let trace: f64 = (0..D).map(|i| cov[(i, i)]).sum();
        let want = (1.0 - c as f64).powi(2) * trace;
        let got = frechet_distance(&a, &scaled);
        assert!((got - want).abs() < 1e-5 * want, "{got} vs {want}");
    }

    /// Units whose values are correlated with their neighbours (a full covariance).
    fn mixed(set: &[f32]) -> Vec<f32> {
        set.chunks_exact(D)
            .flat_map(|r| {
                (0..D)
                    .map(|j| r[j] + 0.8 * r[(j + 1) % D] - 0.5 * r[(j + 7) % D])
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    /// The values the cyclic Jacobi eigen-decomposition gave before faer replaced it.
    #[test]
    fn frechet_and_gaussian_baseline_match_the_jacobi_values() {
        let a = gaussian_set(200, 0.0, 1);
        let same = gaussian_set(200, 0.0, 2);
        let shifted = gaussian_set(300, 0.3, 3);
        let mixed = mixed(&same);
        let close = |got: f64, want: f64| {
            assert!((got - want).abs() < 1e-9 * want, "{got} vs {want}");
        };
        close(frechet_distance(&a, &same), 8.827_241_798_137_63e-2);
        close(frechet_distance(&a, &shifted), 5.133_927_326_308_542);
        close(frechet_distance(&a, &mixed), 1.522_512_144_957_406_8);
        close(frechet_distance(&mixed, &shifted), 3.662_218_612_688_566_7);
        let g = gaussian_units(&mixed, 3, 6);
        let sum: f64 = g.iter().map(|v| *v as f64).sum();
        assert!((sum - 61.302_351_171_616_46).abs() < 1e-4, "{sum}");
        let first = [-0.31030425f32, -0.12843917, 0.014327653, 0.3153305];
        assert!(
            g.iter().zip(first).all(|(x, y)| (x - y).abs() < 1e-6),
            "{g:?}"
        );
    }

    #[test]
    fn metrics_tell_near_from_far() {
        let a = gaussian_set(200, 0.0, 1);
        let same = gaussian_set(200, 0.0, 2);
        let shifted = gaussian_set(200, 0.3, 3);
        let bw = median_pairwise_distance(&a);
        assert!(frechet_distance(&a, &same) < 0.1 * frechet_distance(&a, &shifted));
        assert!(mmd2(&a, &same, bw).abs() < 0.1 * mmd2(&a, &shifted, bw));
        // Fréchet of the same set is ~0; with only the mean moved it is |Δm|² = 56 * 0.09.
        assert!(frechet_distance(&a, &a) < 1e-9);
        let moved: Vec<f32> = a.iter().map(|v| v + 0.3).collect();
        assert!((frechet_distance(&a, &moved) - 56.0 * 0.09).abs() < 1e-3);
        // Copies sit at distance 0 from the training set.
        let copies = random_training_units(&a, 50, 4);
        assert!(nearest_distances(&copies, &a).iter().all(|d| *d == 0.0));
        let s = score("copies", &copies, &a, &same, bw, 15.0);
        assert_eq!(s.copies, 1.0);
    }

    #[test]
    fn gaussian_baseline_matches_the_training_moments() {
        let a = gaussian_set(400, 0.2, 5);
        let g = gaussian_units(&a, 4000, 6);
        let (ma, _) = mean_covariance(&a);
        let (mg, _) = mean_covariance(&g);
        assert!(ma.iter().zip(&mg).all(|(x, y)| (x - y).abs() < 0.02));
    }

    #[test]
    fn jerk_is_zero_for_constant_velocity_and_seen_at_junctions() {
        // Poses moving at constant speed: no jerk anywhere.
        let smooth: Vec<f32> = (0..8 * D)
            .map(|i| (i / PEPPER_JOINTS) as f32 * 0.01)
            .collect();
        let (inside, junction) = jerk(&smooth, 15.0);
        assert!(inside.abs() < 1e-3 && junction.abs() < 1e-3);
        // Each unit restarting from 0: junctions jerk, insides do not.
        let restart: Vec<f32> = (0..8 * D)
            .map(|i| ((i / PEPPER_JOINTS) % UNIT_POSES) as f32 * 0.01)
            .collect();
        let (inside, junction) = jerk(&restart, 15.0);
        assert!(inside < 1e-3 && junction > 1.0, "{inside} {junction}");
    }

    #[test]
    fn values_outside_limits_are_counted() {
        let mut unit = [0.0f32; D];
        for (i, v) in unit.iter_mut().enumerate() {
            let l = PepperJoint::ALL[i % PEPPER_JOINTS].limit();
            *v = 0.5 * (l.lower + l.upper);
        }
        assert_eq!(outside_limits(&unit), 0.0);
        unit[7] = 1.5; // LHand opens at most 0.98
        assert!((outside_limits(&unit) - 1.0 / D as f64).abs() < 1e-12);
    }
}

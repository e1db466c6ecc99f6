//! Each BSDF's sampling against its own density, by Pearson's χ² test (the method of pbrt-v4's
//! `bsdfs_test.cpp`): directions drawn by [`Bsdf::sample`] are counted in a θ × φ grid over the
//! sphere, and the counts are compared with the density [`Bsdf::eval`] returns, integrated over
//! each cell. A sampler that draws from another distribution than the one `eval` reports makes
//! the path tracer's MIS weights and throughputs wrong, and fails here.
//!
//! Delta samples (a smooth coat) are left out of the counts: `eval`'s density covers the
//! continuous lobes only, and integrates to the probability of drawing one of them.

use glam::Vec3;
use metaray::random::SplitMix64;
use metaray::shading::bsdf::{alpha_of, Bsdf};
use std::f64::consts::PI;

const THETA_CELLS: usize = 48;
const PHI_CELLS: usize = 96;
const SAMPLES: usize = 1_000_000;
/// The chance that one correct sampler fails, over all the cases of this file (Šidák's
/// correction spreads it over them).
const SIGNIFICANCE: f64 = 0.01;

/// The direction at polar angle θ from +z and azimuth φ.
fn direction(theta: f64, phi: f64) -> Vec3 {
    let (s, c) = theta.sin_cos();
    Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, c as f32)
}

/// The grid cell of a unit direction.
fn cell_of(w: Vec3) -> usize {
    let theta = (w.z as f64).clamp(-1.0, 1.0).acos();
    let mut phi = (w.y as f64).atan2(w.x as f64);
    if phi < 0.0 {
        phi += 2.0 * PI;
    }
    let i = ((theta / PI * THETA_CELLS as f64) as usize).min(THETA_CELLS - 1);
    let j = ((phi / (2.0 * PI) * PHI_CELLS as f64) as usize).min(PHI_CELLS - 1);
    i * PHI_CELLS + j
}

/// ∫∫ f(θ, φ) sin θ dθ dφ over a rectangle by adaptive Simpson, refined until the halves agree
/// within `tolerance`.
fn integrate(f: &dyn Fn(f64, f64) -> f64, rect: [f64; 4], tolerance: f64, depth: u32) -> f64 {
    let simpson = |[t0, t1, p0, p1]: [f64; 4]| {
        let (tm, pm) = (0.5 * (t0 + t1), 0.5 * (p0 + p1));
        let g = |t: f64, p: f64| f(t, p) * t.sin();
        let weights = [(t0, 1.0), (tm, 4.0), (t1, 1.0)];
        let mut sum = 0.0;
        for (t, wt) in weights {
            sum += wt * (g(t, p0) + 4.0 * g(t, pm) + g(t, p1));
        }
        sum * (t1 - t0) * (p1 - p0) / 36.0
    };
    let [t0, t1, p0, p1] = rect;
    let (tm, pm) = (0.5 * (t0 + t1), 0.5 * (p0 + p1));
    let quarters = [
        [t0, tm, p0, pm],
        [t0, tm, pm, p1],
        [tm, t1, p0, pm],
        [tm, t1, pm, p1],
    ];
    let whole = simpson(rect);
    let parts: f64 = quarters.iter().map(|&q| simpson(q)).sum();
    if depth == 0 || (parts - whole).abs() <= 15.0 * tolerance {
        return parts;
    }
    quarters
        .iter()
        .map(|&q| integrate(f, q, tolerance / 4.0, depth - 1))
        .sum()
}

/// The expected count of each cell: `SAMPLES` × the density integrated over it. A cell that
/// holds one of the lobe's `peaks` is split at it first, so that the integration sees the
/// peak however narrow it is.
fn expected_counts(bsdf: &Bsdf, wo: Vec3, peaks: &[Vec3]) -> Vec<f64> {
    let n = Vec3::Z;
    let pdf = |theta: f64, phi: f64| bsdf.eval(n, wo, direction(theta, phi)).1 as f64;
    let (dt, dp) = (PI / THETA_CELLS as f64, 2.0 * PI / PHI_CELLS as f64);
    let peak_angles: Vec<(usize, f64, f64)> = peaks
        .iter()
        .map(|peak| {
            let theta = (peak.z as f64).clamp(-1.0, 1.0).acos();
            let phi = (peak.y as f64).atan2(peak.x as f64).rem_euclid(2.0 * PI);
            (cell_of(*peak), theta, phi)
        })
        .collect();
    let cell_mass = |i: usize, j: usize| {
        let rect = [
            i as f64 * dt,
            (i + 1) as f64 * dt,
            j as f64 * dp,
            (j + 1) as f64 * dp,
        ];
        let mut pieces = vec![rect];
        for &(cell, theta, phi) in &peak_angles {
            if cell != i * PHI_CELLS + j {
                continue;
            }
            pieces = pieces
                .into_iter()
                .flat_map(|[t0, t1, p0, p1]| {
                    let ts: Vec<(f64, f64)> = if theta > t0 && theta < t1 {
                        vec![(t0, theta), (theta, t1)]
                    } else {
                        vec![(t0, t1)]
                    };
                    let ps: Vec<(f64, f64)> = if phi > p0 && phi < p1 {
                        vec![(p0, phi), (phi, p1)]
                    } else {
                        vec![(p0, p1)]
                    };
                    ts.iter()
                        .flat_map(|&(a, b)| ps.iter().map(move |&(c, d)| [a, b, c, d]))
                        .collect::<Vec<_>>()
                })
                .collect();
        }
        // A tenth of a sample's worth of mass per cell is the integration's allowance.
        let tolerance = 0.1 / SAMPLES as f64 / pieces.len() as f64;
        pieces
            .iter()
            .map(|&piece| integrate(&pdf, piece, tolerance, 10))
            .sum::<f64>()
    };
    // Rows of cells on every core.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows: Vec<Vec<f64>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let cell_mass = &cell_mass;
                scope.spawn(move || {
                    (t..THETA_CELLS)
                        .step_by(threads)
                        .map(|i| (0..PHI_CELLS).map(|j| cell_mass(i, j)).collect::<Vec<_>>())
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let parts: Vec<Vec<Vec<f64>>> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        (0..THETA_CELLS)
            .map(|i| parts[i % threads][i / threads].clone())
            .collect()
    });
    rows.into_iter()
        .flatten()
        .map(|mass| mass * SAMPLES as f64)
        .collect()
}

/// Counts of the cells `SAMPLES` draws of `bsdf.sample` fall in (delta samples left out).
fn observed_counts(bsdf: &Bsdf, wo: Vec3, seed: u64) -> Vec<f64> {
    let mut rng = SplitMix64(seed);
    let mut out = vec![0.0; THETA_CELLS * PHI_CELLS];
    for _ in 0..SAMPLES {
        let u_lobe = rng.next_f32();
        let u = (rng.next_f32(), rng.next_f32());
        if let Some(s) = bsdf.sample(Vec3::Z, wo, u_lobe, u) {
            if !s.delta {
                out[cell_of(s.wi)] += 1.0;
            }
        }
    }
    out
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, nine terms).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    let x = x - 1.0;
    let t = x + 7.5;
    let sum = C[0] + (1..9).map(|k| C[k] / (x + k as f64)).sum::<f64>();
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The regularised upper incomplete gamma function Q(a, x): the chance that a χ² variable of
/// 2a degrees of freedom exceeds 2x (series below a + 1, Lentz's continued fraction above).
fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let prefix = (a * x.ln() - x - ln_gamma(a)).exp();
    if x < a + 1.0 {
        let (mut term, mut sum, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        return 1.0 - sum * prefix;
    }
    let tiny = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / tiny;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let step = d * c;
        h *= step;
        if (step - 1.0).abs() < 1e-15 {
            break;
        }
    }
    prefix * h
}

/// Pearson's statistic over the cells, those expecting fewer than 5 samples pooled into one
/// (and into their neighbour by size until the pool expects 5); returns its p-value and the
/// degrees of freedom.
fn chi_square_p_value(observed: &[f64], expected: &[f64]) -> (f64, usize) {
    let mut cells: Vec<(f64, f64)> = expected
        .iter()
        .copied()
        .zip(observed.iter().copied())
        .collect();
    cells.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut pool_expected, mut pool_observed) = (0.0, 0.0);
    let mut statistic = 0.0;
    let mut used = 0usize;
    for (e, o) in cells {
        if e == 0.0 {
            assert!(o == 0.0, "a sample fell in a cell of density zero");
            continue;
        }
        if pool_expected + e < 5.0 {
            pool_expected += e;
            pool_observed += o;
            continue;
        }
        let (e, o) = if pool_expected > 0.0 {
            let merged = (pool_expected + e, pool_observed + o);
            pool_expected = 0.0;
            pool_observed = 0.0;
            merged
        } else {
            (e, o)
        };
        statistic += (o - e) * (o - e) / e;
        used += 1;
    }
    if pool_expected > 0.0 {
        statistic += (pool_observed - pool_expected).powi(2) / pool_expected;
        used += 1;
    }
    let dof = used.saturating_sub(1).max(1);
    (gamma_q(dof as f64 / 2.0, statistic / 2.0), dof)
}

/// `wo` at polar angle `theta` in the xz-plane.
fn outgoing(theta: f64) -> Vec3 {
    direction(theta, 0.0)
}

/// The mirror direction of `wo` about the normal, and, for a dielectric, its refraction.
fn peaks(bsdf: &Bsdf, wo: Vec3) -> Vec<Vec3> {
    let mirror = Vec3::new(-wo.x, -wo.y, wo.z);
    let mut out = vec![mirror];
    if let Bsdf::Dielectric { eta, .. } = *bsdf {
        let sin2_t = (1.0 - wo.z * wo.z) / (eta * eta);
        if sin2_t < 1.0 {
            out.push((-wo / eta + Vec3::Z * (wo.z / eta - (1.0 - sin2_t).sqrt())).normalize());
        }
    }
    out
}

#[test]
fn sampling_matches_eval_by_chi_square() {
    let albedo = Vec3::new(0.9, 0.5, 0.2);
    let mut cases = vec![(Bsdf::Diffuse { albedo }, 0.7)];
    // Sharp (0.05), medium (0.3) and broad (0.7) lobes.
    for roughness in [0.05f32, 0.3, 0.7] {
        let alpha = alpha_of(roughness);
        cases.push((Bsdf::Metal { f0: albedo, alpha }, 0.6));
        cases.push((
            Bsdf::Plastic {
                albedo,
                ior: 1.5,
                alpha,
            },
            1.0,
        ));
        cases.push((Bsdf::Dielectric { eta: 1.5, alpha }, 0.8));
        // From inside water, beyond the critical angle at 1.0 rad: total internal reflection
        // of the microfacets that face away.
        cases.push((
            Bsdf::Dielectric {
                eta: 1.0 / 1.33,
                alpha,
            },
            if roughness < 0.1 { 0.5 } else { 1.0 },
        ));
    }
    // A smooth coat: its delta lobe is left out, the base is counted.
    cases.push((
        Bsdf::Plastic {
            albedo,
            ior: 1.5,
            alpha: 0.0,
        },
        0.9,
    ));
    let per_case = 1.0 - (1.0 - SIGNIFICANCE).powf(1.0 / cases.len() as f64);
    let mut failures = Vec::new();
    for (k, (bsdf, theta)) in cases.iter().enumerate() {
        let wo = outgoing(*theta);
        let expected = expected_counts(bsdf, wo, &peaks(bsdf, wo));
        let observed = observed_counts(bsdf, wo, 100 + k as u64);
        let (p, dof) = chi_square_p_value(&observed, &expected);
        let total: f64 = expected.iter().sum();
        let drawn: f64 = observed.iter().sum();
        println!(
            "{bsdf:?} at θo = {theta}: p = {p:.4} ({dof} degrees of freedom); expected {total:.0}, drawn {drawn:.0} non-delta samples"
        );
        if p < per_case {
            failures.push(format!("{bsdf:?} at θo = {theta}: p = {p:.3e}"));
        }
    }
    assert!(
        failures.is_empty(),
        "sampling differs from eval (significance {per_case:.2e} a case): {failures:#?}"
    );
}

/// The test itself rejects a sampler whose distribution is off: a GGX metal sampled with a
/// lobe a tenth wider than it reports.
#[test]
fn chi_square_rejects_a_sampler_that_is_off() {
    let wo = outgoing(0.6);
    let reported = Bsdf::Metal {
        f0: Vec3::ONE,
        alpha: 0.2,
    };
    let drawn = Bsdf::Metal {
        f0: Vec3::ONE,
        alpha: 0.22,
    };
    let expected = expected_counts(&reported, wo, &peaks(&reported, wo));
    let observed = observed_counts(&drawn, wo, 7);
    let (p, _) = chi_square_p_value(&observed, &expected);
    assert!(p < 1e-6, "a 10 % wider lobe went unnoticed: p = {p}");
}

/// The p-value function itself: known quantiles of χ².
#[test]
fn gamma_q_gives_known_chi_square_tails() {
    // P(χ²₁ > 3.841) = 0.05, P(χ²₁₀ > 23.209) = 0.01, P(χ²₁₀₀ > 124.342) = 0.05.
    for (dof, x, p) in [
        (1.0, 3.841_459, 0.05),
        (10.0, 23.209_25, 0.01),
        (100.0, 124.342, 0.05),
    ] {
        let q = gamma_q(dof / 2.0, x / 2.0);
        assert!(
            (q - p).abs() < 1e-4 * p.max(1e-3) * 10.0,
            "{dof}: {q} vs {p}"
        );
    }
}

//! Synthetic scenes shaped like the data users bring, for benchmarks and correctness tests.
//!
//! The paper's demos are sparse (each support holds a few other centers). Particle simulations and
//! molecules are dense: an SPH fluid is rendered with supports of about 4 particle radii, so each
//! support holds ≈ 45 other particles, and a protein's atoms ≈ 15 others ([`crate::model::mean_neighbours`]).
//! These generators produce such scenes deterministically from a seed, at any size.

use crate::kernel::Kernel;
use crate::model::Ball;
use crate::random::SplitMix64;
use crate::scene::Scene;
use glam::Vec3;

/// Particle radius of [`dense_fluid`], as in SPlisHSPlasH's examples.
pub const FLUID_PARTICLE_RADIUS: f32 = 0.025;

/// Lattice spacing of [`dense_fluid`] in particle radii (SPlisHSPlasH: ≈ 1.8).
pub const FLUID_SPACING_RADII: f32 = 1.8;

/// Support radius of [`dense_fluid`] in particle radii, as users render SPH fluids.
pub const FLUID_SUPPORT_RADII: f32 = 4.0;

/// Iso-value that puts the surface of [`dense_fluid`] about one particle radius outside the
/// outermost particles (the field inside the bulk is ≈ 10 with the `povray` kernel).
pub const FLUID_THRESHOLD: f32 = 3.0;

/// Radius multiplier of [`molecule`]: support = van der Waals radius × this.
pub const MOLECULE_RADIUS_SCALE: f32 = 1.6;

/// Iso-value of [`molecule`].
pub const MOLECULE_THRESHOLD: f32 = 0.5;

/// A splash of SPH fluid with `count` particles: a pool (a jittered lattice, three quarters of
/// the particles), a falling drop above it (a fifth) and a crown of spray droplets around the
/// impact point (the rest). Spacing, support and threshold as the constants above.
pub fn dense_fluid(count: usize, seed: u64) -> Vec<Ball> {
    let mut rng = SplitMix64(seed);
    let spacing = FLUID_PARTICLE_RADIUS * FLUID_SPACING_RADII;
    let support = FLUID_PARTICLE_RADIUS * FLUID_SUPPORT_RADII;
    let water = [0.35, 0.55, 0.9];
    let mut balls = Vec::with_capacity(count);
    let jittered = |rng: &mut SplitMix64, p: Vec3| {
        let j = 0.15 * spacing;
        Ball::new(
            p + Vec3::new(rng.range(-j, j), rng.range(-j, j), rng.range(-j, j)),
            support,
            1.0,
        )
        .with_color(water)
    };
    let pool = count * 3 / 4;
    // A slab four times as wide and deep as it is thick.
    let layers = ((pool as f32 / 16.0).cbrt().round() as usize).max(1);
    let side = ((pool as f32 / layers as f32).sqrt().ceil() as usize).max(1);
    'pool: for y in 0..layers {
        for x in 0..side {
            for z in 0..side {
                if balls.len() == pool {
                    break 'pool;
                }
                let p = Vec3::new(x as f32, y as f32, z as f32) * spacing;
                balls.push(jittered(&mut rng, p));
            }
        }
    }
    let width = side as f32 * spacing;
    let depth = layers as f32 * spacing;
    let impact = Vec3::new(0.5 * width, depth, 0.5 * width);
    // The drop: lattice points inside a sphere, well above the pool.
    let drop = count / 5;
    let drop_radius = (drop as f32 * spacing.powi(3) * 3.0 / (4.0 * std::f32::consts::PI)).cbrt();
    let drop_center = impact + Vec3::Y * (2.5 * drop_radius + 4.0 * support);
    let cells = (drop_radius / spacing).ceil() as i32 + 1;
    let mut drop_points = Vec::new();
    for x in -cells..=cells {
        for y in -cells..=cells {
            for z in -cells..=cells {
                let offset = Vec3::new(x as f32, y as f32, z as f32) * spacing;
                drop_points.push(offset);
            }
        }
    }
    drop_points.sort_by(|a, b| a.length_squared().total_cmp(&b.length_squared()));
    for offset in drop_points.into_iter().take(drop) {
        balls.push(jittered(&mut rng, drop_center + offset));
    }
    // The crown: droplets of 1–7 particles on a ring around the impact, thrown up and out.
    let ring = 0.3 * width.min(8.0 * drop_radius + 8.0 * support);
    while balls.len() < count {
        let angle = rng.range(0.0, std::f32::consts::TAU);
        let r = ring * rng.range(0.8, 1.2);
        let center = impact
            + Vec3::new(
                r * angle.cos(),
                rng.range(1.0, 3.0) * drop_radius,
                r * angle.sin(),
            );
        let size = 1 + (rng.next_u64() % 7) as usize;
        for k in 0..size.min(count - balls.len()) {
            let offset = Vec3::new((k % 2) as f32, ((k / 2) % 2) as f32, (k / 4) as f32) * spacing;
            balls.push(jittered(&mut rng, center + offset));
        }
    }
    balls
}

/// The velocities (units per second) of [`dense_fluid`]'s particles, in its order: the pool
/// sloshing slowly, the drop falling at 2.5 units/s with a little spin, the crown's droplets
/// thrown up and out from the impact at 1–2 units/s, each with a little jitter. They are a
/// plausible splash to blur, not a simulation.
pub fn dense_fluid_velocities(balls: &[Ball], seed: u64) -> Vec<Vec3> {
    let mut rng = SplitMix64(seed ^ 0x7E10_C17E);
    let count = balls.len();
    let (pool, drop) = (count * 3 / 4, count / 5);
    let bounds = crate::scene::support_bounds(&balls[..pool.max(1).min(count)]);
    let impact = Vec3::new(bounds.center().x, bounds.upper().y, bounds.center().z);
    let drop_center = balls[pool..(pool + drop).min(count)]
        .iter()
        .map(Ball::center)
        .sum::<Vec3>()
        / drop.max(1) as f32;
    let mut jitter = |scale: f32| {
        Vec3::new(
            rng.range(-scale, scale),
            rng.range(-scale, scale),
            rng.range(-scale, scale),
        )
    };
    balls
        .iter()
        .enumerate()
        .map(|(i, ball)| {
            let p = ball.center();
            if i < pool {
                let swirl = Vec3::new(-(p.z - impact.z), 0.0, p.x - impact.x) * 0.3;
                swirl + jitter(0.02)
            } else if i < pool + drop {
                let spin = Vec3::new(p.z - drop_center.z, 0.0, -(p.x - drop_center.x)) * 2.0;
                Vec3::new(0.0, -2.5, 0.0) + spin + jitter(0.05)
            } else {
                let out = Vec3::new(p.x - impact.x, 0.0, p.z - impact.z).normalize_or_zero();
                out * 1.2 + Vec3::Y * 1.5 + jitter(0.3)
            }
        })
        .collect()
}

/// Writes `frames` consecutive frames of [`dense_fluid`]'s splash of `count` particles into
/// `folder` as SPlisHSPlasH writes them (`ParticleData_Fluid_{n}.vtk`, n from 1: legacy binary
/// VTK, an unstructured grid of vertices with an `id` scalar and a `velocity` field), the
/// particles moving along [`dense_fluid_velocities`] for `interval` seconds a frame. Returns
/// the sequence's pattern (`folder/ParticleData_Fluid_{}.vtk`): the film workload.
pub fn write_splash_sequence(
    folder: &std::path::Path,
    count: usize,
    frames: u32,
    interval: f32,
) -> std::io::Result<std::path::PathBuf> {
    let seed = 0xF1D0 + count as u64;
    let balls = dense_fluid(count, seed);
    let velocities = dense_fluid_velocities(&balls, seed);
    for frame in 1..=frames {
        let t = (frame - 1) as f32 * interval;
        let positions: Vec<Vec3> = balls
            .iter()
            .zip(&velocities)
            .map(|(b, v)| b.center() + *v * t)
            .collect();
        let path = folder.join(format!("ParticleData_Fluid_{frame}.vtk"));
        std::fs::write(path, splishsplash_vtk(&positions, &velocities))?;
    }
    Ok(folder.join("ParticleData_Fluid_{}.vtk"))
}

/// A SPlisHSPlasH particle frame: legacy VTK, binary (big-endian), with ids 0.. and velocities.
fn splishsplash_vtk(positions: &[Vec3], velocities: &[Vec3]) -> Vec<u8> {
    let n = positions.len();
    let mut out = format!(
        "# vtk DataFile Version 4.1\nSPlisHSPlasH particle data\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS {n} float\n"
    )
    .into_bytes();
    let floats = |out: &mut Vec<u8>, vectors: &[Vec3]| {
        for v in vectors {
            for c in v.to_array() {
                out.extend_from_slice(&c.to_be_bytes());
            }
        }
        out.push(b'\n');
    };
    floats(&mut out, positions);
    out.extend_from_slice(format!("CELLS {n} {}\n", 2 * n).as_bytes());
    for i in 0..n as i32 {
        out.extend_from_slice(&1i32.to_be_bytes());
        out.extend_from_slice(&i.to_be_bytes());
    }
    out.extend_from_slice(format!("\nCELL_TYPES {n}\n").as_bytes());
    for _ in 0..n {
        out.extend_from_slice(&1i32.to_be_bytes());
    }
    out.extend_from_slice(
        format!("\nPOINT_DATA {n}\nSCALARS id unsigned_int 1\nLOOKUP_TABLE id_table\n").as_bytes(),
    );
    for i in 0..n as u32 {
        out.extend_from_slice(&i.to_be_bytes());
    }
    out.extend_from_slice(format!("\nFIELD FieldData 1\nvelocity 3 {n} float\n").as_bytes());
    floats(&mut out, velocities);
    out
}

/// A globular molecule of `count` heavy atoms: a self-avoiding-ish random walk with a bond
/// length of 1.5 Å folded into a sphere of protein density (≈ 17 Å³ per heavy atom), elements
/// in protein proportions with their van der Waals radii × [`MOLECULE_RADIUS_SCALE`] and CPK
/// colors.
pub fn molecule(count: usize, seed: u64) -> Vec<Ball> {
    // (van der Waals radius in Å, CPK color, share in per mille): C, N, O, S.
    const ELEMENTS: [(f32, [f32; 3], u64); 4] = [
        (1.70, [0.56, 0.56, 0.56], 630),
        (1.55, [0.19, 0.31, 0.97], 170),
        (1.52, [1.0, 0.05, 0.05], 180),
        (1.80, [1.0, 1.0, 0.19], 20),
    ];
    let mut rng = SplitMix64(seed);
    let globule = (count as f32 * 17.0 * 3.0 / (4.0 * std::f32::consts::PI)).cbrt();
    let mut balls = Vec::with_capacity(count);
    let mut position = Vec3::ZERO;
    let mut direction = Vec3::X;
    for _ in 0..count {
        let draw = rng.next_u64() % 1000;
        let mut acc = 0;
        let (radius, color, _) = ELEMENTS
            .iter()
            .copied()
            .find(|&(_, _, share)| {
                acc += share;
                draw < acc
            })
            .unwrap_or(ELEMENTS[0]);
        balls.push(Ball::new(position, radius * MOLECULE_RADIUS_SCALE, 1.0).with_color(color));
        // A bond angle of about 110°: the next direction stays within 70° of the last one,
        // turned back towards the center once the walk leaves the globule.
        let turn = Vec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        direction = (direction + 1.2 * turn).normalize_or(Vec3::Y);
        if position.length() > globule {
            direction = (direction - position.normalize()).normalize_or(Vec3::Y);
        }
        position += direction * 1.5;
    }
    balls
}

/// The benchmark scenes beyond the demos, each as the user would render it (names `fluid-20k`,
/// `molecule-50k`, `sparse-10m`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Workload {
    /// [`dense_fluid`] with this many particles.
    DenseFluid(usize),
    /// [`molecule`] with this many atoms.
    Molecule(usize),
    /// The demos' sparse swirling clusters ([`crate::scene::swirling_clusters`]) with this many
    /// balls, for sizes past the demos (10 M).
    Sparse(usize),
}

impl Workload {
    /// A name for tables: `fluid-20k`, `molecule-50k`.
    pub fn name(self) -> String {
        let (kind, count) = match self {
            Workload::DenseFluid(n) => ("fluid", n),
            Workload::Molecule(n) => ("molecule", n),
            Workload::Sparse(n) => ("sparse", n),
        };
        if count % 1_000_000 == 0 {
            format!("{kind}-{}m", count / 1_000_000)
        } else if count % 1000 == 0 {
            format!("{kind}-{}k", count / 1000)
        } else {
            format!("{kind}-{count}")
        }
    }

    /// Balls in the scene.
    pub fn ball_count(self) -> usize {
        match self {
            Workload::DenseFluid(n) | Workload::Molecule(n) | Workload::Sparse(n) => n,
        }
    }

    /// Parses a name as printed by [`Workload::name`].
    pub fn from_name(name: &str) -> Option<Workload> {
        let (kind, size) = name.split_once('-')?;
        let (digits, scale) = match size.as_bytes().last()? {
            b'k' => (&size[..size.len() - 1], 1000),
            b'm' => (&size[..size.len() - 1], 1_000_000),
            _ => (size, 1),
        };
        let count = digits.parse::<usize>().ok()?.checked_mul(scale)?;
        if count == 0 {
            return None;
        }
        match kind {
            "fluid" => Some(Workload::DenseFluid(count)),
            "molecule" => Some(Workload::Molecule(count)),
            "sparse" => Some(Workload::Sparse(count)),
            _ => None,
        }
    }

    /// The velocities of the scene's balls, in their order: [`dense_fluid_velocities`] for a
    /// fluid; others stand still.
    pub fn velocities(self, scene: &Scene) -> Vec<Vec3> {
        match self {
            Workload::DenseFluid(n) => dense_fluid_velocities(&scene.balls, 0xF1D0 + n as u64),
            _ => vec![Vec3::ZERO; scene.balls.len()],
        }
    }

    /// The scene: the balls with their kernel and threshold, a framing camera, lights and
    /// ground.
    pub fn scene(self, aspect: f32) -> Scene {
        match self {
            Workload::DenseFluid(n) => Scene::around(
                dense_fluid(n, 0xF1D0 + n as u64),
                Kernel::Povray,
                FLUID_THRESHOLD,
                aspect,
            ),
            Workload::Molecule(n) => Scene::around(
                molecule(n, 0xA70 + n as u64),
                Kernel::Povray,
                MOLECULE_THRESHOLD,
                aspect,
            ),
            Workload::Sparse(n) => Scene::around(
                crate::scene::swirling_clusters(n, crate::scene::demo_seed(n), 0.0),
                Kernel::Povray,
                0.5,
                aspect,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mean_neighbours;

    /// The film sequence reads back as SPlisHSPlasH's files do: its positions, ids and
    /// velocities, and each frame is the last moved by its velocities over the interval.
    #[test]
    fn the_splash_sequence_reads_back_with_its_ids_and_velocities() {
        let dir = tempfile::tempdir().unwrap();
        let pattern = write_splash_sequence(dir.path(), 500, 2, 0.1).unwrap();
        let frame = |n: u32| {
            let path = pattern.to_string_lossy().replace("{}", &n.to_string());
            crate::particles::read_particles(std::path::Path::new(&path), None).unwrap()
        };
        let (first, second) = (frame(1), frame(2));
        assert_eq!(first.positions.len(), 500);
        let v = crate::particles::velocities(dir.path(), &first, None).unwrap();
        let by_id =
            crate::particles::velocities_by_id((dir.path(), &first), (dir.path(), &second), 0.1)
                .unwrap();
        for (a, b) in v.iter().zip(&by_id) {
            assert!((*a - *b).length() < 1e-3, "{a} vs {b}");
        }
        let ids = first.attribute("id").unwrap();
        assert_eq!(ids.values[..3], [0.0, 1.0, 2.0]);
    }

    #[test]
    fn neighbours_match_a_brute_force_count() {
        let mut balls = molecule(600, 3);
        balls.truncate(500);
        balls.push(Ball::new(Vec3::splat(40.0), 9.0, 1.0));
        let pairs: usize = balls
            .iter()
            .enumerate()
            .map(|(i, a)| {
                balls
                    .iter()
                    .enumerate()
                    .filter(|&(j, b)| {
                        let r = a.support_radius;
                        i != j && (a.center() - b.center()).length_squared() < r * r
                    })
                    .count()
            })
            .sum();
        let expected = pairs as f64 / balls.len() as f64;
        assert!((mean_neighbours(&balls) - expected).abs() < 1e-9);
        assert_eq!(mean_neighbours(&[]), 0.0);
    }

    #[test]
    fn names_round_trip() {
        for w in [
            Workload::DenseFluid(20_000),
            Workload::DenseFluid(1_000_000),
            Workload::Molecule(1234),
            Workload::Sparse(10_000_000),
        ] {
            assert_eq!(Workload::from_name(&w.name()), Some(w));
        }
        assert_eq!(Workload::from_name("fluid-0k"), None);
        assert_eq!(Workload::from_name("gas-1k"), None);
    }

    #[test]
    fn generators_are_deterministic_and_dense() {
        let fluid = dense_fluid(20_000, 7);
        assert_eq!(fluid.len(), 20_000);
        assert_eq!(fluid, dense_fluid(20_000, 7));
        let neighbours = mean_neighbours(&fluid);
        assert!(
            (30.0..60.0).contains(&neighbours),
            "fluid: {neighbours} neighbours"
        );
        let atoms = molecule(5000, 7);
        assert_eq!(atoms.len(), 5000);
        let neighbours = mean_neighbours(&atoms);
        assert!(
            (3.0..20.0).contains(&neighbours),
            "molecule: {neighbours} neighbours"
        );
    }
}

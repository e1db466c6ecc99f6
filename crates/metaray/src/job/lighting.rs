//! Resolving how the frames are lit and seen: the integrator and the settings that apply to
//! it alone, the lights, the environment, the thin lens and the ao buffer's reach. Part of
//! [`RenderJob::resolve`] (`resolve.rs` holds the source, frames and image).

use super::resolve::Resolver;
use super::RenderJob;
use crate::error::{Error, Result};
use crate::light::MAX_RADIANCE;
use crate::scene::{Background, Integrator, MaterialKind, PointLight, SphereLight};
use crate::settings::{self, default, name, LightEntry, Name};
use glam::Vec3;
use std::path::Path;

impl RenderJob {
    /// The `ao` buffer's reach, for the `ao` AOV or an EXR output (whose `AO` layer uses it).
    pub(super) fn resolve_ao_distance(r: &Resolver) -> Result<Option<f32>> {
        let v = &r.values;
        let exr = v.output.as_deref().is_some_and(|o| {
            Path::new(o)
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
        });
        if r.is_set(name::ao_distance) && v.aov.as_deref() != Some("ao") && !exr {
            return Err(r.bad(
                name::ao_distance,
                r.shown(name::ao_distance),
                "applies to the ao buffer (--aov ao) and an EXR output's AO layer",
            ));
        }
        Ok(v.ao_distance)
    }

    /// The thin lens: a focus distance with an aperture alone (the aperture's integrators are
    /// the table's).
    pub(super) fn resolve_lens(r: &Resolver) -> Result<crate::camera::Lens> {
        let v = &r.values;
        let aperture = v.aperture.unwrap_or(default::aperture);
        if aperture == 0.0 && r.is_set(name::focus_distance) {
            return Err(r.bad(
                name::focus_distance,
                r.shown(name::focus_distance),
                "focuses a lens: give an aperture above 0 too",
            ));
        }
        Ok(crate::camera::Lens {
            aperture,
            focus_distance: v.focus_distance,
        })
    }

    /// The lights replacing the source's: `--light` positions and `[[lights]]` tables (a point
    /// with `intensity`, or a sphere with `radius` and `radiance`), and `--sphere-light`s.
    pub(super) fn resolve_lights(
        r: &Resolver,
        integrator: Integrator,
    ) -> Result<Option<(Vec<PointLight>, Vec<SphereLight>)>> {
        let v = &r.values;
        let entries = v.lights.as_deref().unwrap_or_default();
        let flags = v.sphere_lights.as_deref().unwrap_or_default();
        if entries.is_empty() && flags.is_empty() {
            return Ok(None);
        }
        let is_sphere = |e: &LightEntry| matches!(e, LightEntry::Table(t) if t.radius.is_some() || t.radiance.is_some());
        // n point lights share the energy of one: 1/√n each in the channel-wise norm.
        let point_count = entries.iter().filter(|e| !is_sphere(e)).count();
        let default = Vec3::splat(1.0 / (point_count.max(1) as f32).sqrt());
        let (mut points, mut spheres) = (Vec::new(), Vec::new());
        for entry in entries {
            match entry {
                LightEntry::Position(p) => points.push(PointLight {
                    position: Vec3::from_array(*p),
                    intensity: default,
                }),
                LightEntry::Table(t) if is_sphere(entry) => {
                    let (Some(radius), Some(radiance)) = (t.radius, t.radiance) else {
                        return Err(r.bad(
                            name::lights,
                            Vec3::from_array(t.position),
                            "a sphere light gives both radius and radiance",
                        ));
                    };
                    if t.intensity.is_some() {
                        return Err(r.bad(
                            name::lights,
                            Vec3::from_array(t.position),
                            "a light gives intensity (a point) or radius and radiance (a sphere), not both",
                        ));
                    }
                    spheres.push(SphereLight {
                        center: Vec3::from_array(t.position),
                        radius,
                        radiance: Vec3::from_array(radiance),
                    });
                }
                LightEntry::Table(t) => points.push(PointLight {
                    position: Vec3::from_array(t.position),
                    intensity: t.intensity.map_or(default, Vec3::from_array),
                }),
            }
        }
        for &[x, y, z, radius, red, green, blue] in flags {
            spheres.push(SphereLight {
                center: Vec3::new(x, y, z),
                radius,
                radiance: Vec3::new(red, green, blue),
            });
        }
        let bright =
            |c: Vec3| !(c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= MAX_RADIANCE);
        if let Some(l) = points
            .iter()
            .find(|l| !l.position.is_finite() || bright(l.intensity))
        {
            return Err(r.bad(
                name::lights,
                l.position,
                "positions must be finite, intensities between 0 and 1e20",
            ));
        }
        let name = if flags.is_empty() {
            name::lights
        } else {
            name::sphere_lights
        };
        if let Some(l) = spheres.iter().find(|l| {
            !(l.center.is_finite() && l.radius.is_finite()) || l.radius <= 0.0 || bright(l.radiance)
        }) {
            return Err(r.bad(
                name,
                format!("{} radius {}", l.center, l.radius),
                "a sphere light needs a finite centre, a radius > 0 and a radiance from 0 to 1e20",
            ));
        }
        if !spheres.is_empty() && !integrator.spec().sphere_lights {
            return Err(r.bad(
                name,
                format!("{} radius {}", spheres[0].center, spheres[0].radius),
                "sphere lights are the path integrator's (give integrator = \"path\")",
            ));
        }
        Ok(Some((points, spheres)))
    }

    /// The environment: `--environment R,G,B|FILE`, `[environment] radiance` or `map`; `None`
    /// leaves the background (the sky gradient or `background`).
    pub(super) fn resolve_environment(r: &Resolver) -> Result<Option<Background>> {
        let v = &r.values;
        let given: Vec<Name> = [name::environment, name::radiance, name::environment_map]
            .into_iter()
            .filter(|&name| r.is_set(name))
            .collect();
        if given.len() > 1 {
            return Err(r.bad(
                given[1],
                r.shown(given[1]),
                format!(
                    "conflicts with {}: give one environment",
                    r.called(given[0])
                ),
            ));
        }
        if let Some(&name) = given.first() {
            for other in [name::background, name::horizon, name::zenith] {
                if r.is_set(other) {
                    return Err(r.bad(
                        other,
                        r.shown(other),
                        format!(
                            "conflicts with the environment ({}): an environment is what rays that leave the scene see",
                            r.called(name)
                        ),
                    ));
                }
            }
        }
        // A map that cannot be read is bad input, named by its setting.
        let map = |name: Name, path: &Path| -> Result<Option<Background>> {
            let map = crate::light::environment::EnvironmentMap::read(path).map_err(|e| {
                let reason = match e {
                    Error::Input { reason, .. } => reason,
                    Error::Io { source, .. } => source.to_string(),
                    other => other.to_string(),
                };
                r.bad(name, path.display(), reason)
            })?;
            Ok(Some(Background::Map(std::sync::Arc::new(map))))
        };
        if let Some(text) = &v.environment {
            let numbers: Vec<&str> = text.split(',').map(str::trim).collect();
            let looks_numeric = numbers.iter().all(|n| n.parse::<f32>().is_ok());
            if !looks_numeric {
                if text.is_empty() {
                    return Err(r.bad(name::environment, "''", "give r,g,b or a map's file name"));
                }
                return map(name::environment, Path::new(text));
            }
            let c: Vec<f32> = numbers.iter().filter_map(|n| n.parse().ok()).collect();
            if c.len() != 3 || c.iter().any(|x| !(0.0..=MAX_RADIANCE).contains(x)) {
                return Err(r.bad(
                    name::environment,
                    text,
                    "a radiance is three numbers from 0 to 1e20",
                ));
            }
            return Ok(Some(Background::Constant(Vec3::new(c[0], c[1], c[2]))));
        }
        if let Some(c) = v.radiance {
            return Ok(Some(Background::Constant(Vec3::from_array(c))));
        }
        match &v.environment_map {
            Some(path) => map(name::environment_map, path),
            None => Ok(None),
        }
    }

    /// The integrator, refusing the settings that do not apply to it or to the material, as
    /// the settings table's entries say ([`crate::settings::Spec::integrators`] and
    /// [`crate::settings::Spec::materials`]).
    pub(super) fn resolve_integrator(r: &Resolver) -> Result<Integrator> {
        let v = &r.values;
        let integrator = r
            .named(name::integrator, v.integrator.as_ref(), |name| {
                Integrator::named(name, v.seed.unwrap_or(default::seed))
            })?
            .unwrap_or_default();
        let material_types = integrator.spec().material_types;
        let material = r
            .named(name::material, v.material.as_ref(), MaterialKind::from_name)?
            .unwrap_or_default();
        let material = MaterialKind::NAMES[material as usize];
        for spec in settings::all()
            .iter()
            .filter(|spec| r.is_set(spec.setting()))
        {
            let reason =
                if !spec.integrators.is_empty() && !spec.integrators.contains(&integrator.name()) {
                    spec.otherwise.replace("{integrator}", integrator.name())
                } else if material_types
                    && !spec.materials.is_empty()
                    && !spec.materials.contains(&material)
                {
                    format!(
                        "applies to {} only (the material is {material})",
                        and_list(spec.materials)
                    )
                } else {
                    continue;
                };
            return Err(r.bad(spec.setting(), r.shown(spec.setting()), reason));
        }
        Ok(integrator)
    }
}

/// `a`, `a and b`, `a, b and c`.
fn and_list(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => one.to_string(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

//! POV-Ray 3.7 export, the reference renderer for the `povray` kernel: its `blob` component
//! `sphere { c, R, s }` has exactly the field `s·(1 − (r/R)²)²` and it solves the quartic exactly.
//!
//! Matching conventions: `right -x*W/H` turns POV-Ray's left-handed camera into our right-handed
//! one; its `angle` is the horizontal field of view. A depth image comes from a function pigment
//! of the distance to the camera written as a linear 16-bit grayscale PNG.

use crate::error::{Error, Result};
use crate::frame::RenderSettings;
use crate::kernel::Kernel;
use crate::scene::{Background, Scene};
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

/// What a POV-Ray export renders.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PovMode {
    /// The full Whitted image: lights, shadows, reflections, ground, sky.
    Shaded,
    /// White blobs on black.
    Mask,
    /// Gray level = distance to the camera / `max_distance`; misses are white.
    Depth {
        /// Distance mapped to white.
        max_distance: f32,
    },
}

fn vector(v: glam::Vec3) -> String {
    format!("<{}, {}, {}>", v.x, v.y, v.z)
}

/// The scene as POV-Ray SDL for an image of `settings.width × settings.height`.
pub fn scene_to_pov(scene: &Scene, settings: &RenderSettings, mode: PovMode) -> Result<String> {
    if scene.kernel != Kernel::Povray {
        return Err(Error::InvalidParameter {
            name: "kernel".into(),
            value: scene.kernel.name().into(),
            reason: "POV-Ray's blob only has the povray kernel".into(),
        });
    }
    let aspect = settings.width as f32 / settings.height as f32;
    let frame = scene.camera.frame(settings.width, settings.height);
    let camera = &scene.camera;
    let mut pov = String::new();
    let trace_level = settings.max_depth + 1;
    writeln!(pov, "#version 3.7;").ok();
    writeln!(
        pov,
        "global_settings {{ assumed_gamma 1.0 max_trace_level {trace_level} }}"
    )
    .ok();
    writeln!(
        pov,
        "camera {{ perspective location {} right -x*{aspect} up y sky {} angle {} look_at {} }}",
        vector(camera.position),
        vector(camera.up),
        frame.fov_x_degrees(),
        vector(camera.look_at)
    )
    .ok();
    let blob_finish = match mode {
        PovMode::Shaded => {
            let m = &scene.material;
            format!(
                "finish {{ ambient {} diffuse 1 specular {} roughness {} reflection {} }}",
                m.ambient,
                m.specular,
                1.0 / m.shininess,
                m.mirror
            )
        }
        _ => "finish { ambient 0 emission 1 diffuse 0 }".to_string(),
    };
    match mode {
        PovMode::Shaded => {
            match &scene.background {
                Background::Constant(c) => writeln!(pov, "background {{ rgb {} }}", vector(*c)).ok(),
                // (The cross-checks compare Whitted frames under a sky or a colour.)
                Background::Map(_) => {
                    writeln!(pov, "// the environment map is not exported\nbackground {{ rgb 0 }}")
                        .ok()
                }
                Background::Sky { horizon, zenith } => writeln!(
                    pov,
                    "sky_sphere {{ pigment {{ gradient y color_map {{ [0 rgb {}] [1 rgb {}] }} }} }}",
                    vector(*horizon),
                    vector(*zenith)
                )
                .ok(),
            };
            for light in &scene.lights {
                writeln!(
                    pov,
                    "light_source {{ {} color rgb {} }}",
                    vector(light.position),
                    vector(light.intensity)
                )
                .ok();
            }
            if let Some(g) = &scene.ground {
                writeln!(
                    pov,
                    "plane {{ y, {} pigment {{ checker rgb {} rgb {} scale {} }} finish {{ ambient {} diffuse 1 reflection {} }} }}",
                    g.height,
                    vector(g.colors[0]),
                    vector(g.colors[1]),
                    g.check_size,
                    scene.material.ambient,
                    g.mirror
                )
                .ok();
            }
        }
        PovMode::Mask => {
            writeln!(pov, "background {{ rgb 0 }}").ok();
        }
        PovMode::Depth { .. } => {
            writeln!(pov, "background {{ rgb 1 }}").ok();
        }
    }
    writeln!(pov, "blob {{ threshold {}", scene.threshold).ok();
    for (i, ball) in scene.balls.iter().enumerate() {
        let [x, y, z] = ball.center;
        if let Some(shape) = scene.shapes.get(i) {
            // The unit sphere through the ball's map: POV-Ray's `matrix` maps row vectors
            // (P′ = P·A), so its rows are the columns of the map F = M⁻¹ to the world.
            let f = shape.matrix().inverse();
            let [a, b, c] = [f.x_axis, f.y_axis, f.z_axis];
            let pigment = match mode {
                PovMode::Shaded => {
                    let [r, g, b] = ball.color;
                    format!(" pigment {{ rgb <{r}, {g}, {b}> }}")
                }
                _ => String::new(),
            };
            writeln!(
                pov,
                "  sphere {{ <0, 0, 0>, 1, {}{pigment} matrix <{}, {}, {}, {}, {}, {}, {}, {}, {}, {x}, {y}, {z}> }}",
                ball.strength, a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z
            )
            .ok();
            continue;
        }
        match mode {
            PovMode::Shaded => {
                let [r, g, b] = ball.color;
                writeln!(
                    pov,
                    "  sphere {{ <{x}, {y}, {z}>, {}, {} pigment {{ rgb <{r}, {g}, {b}> }} }}",
                    ball.support_radius, ball.strength
                )
            }
            _ => writeln!(
                pov,
                "  sphere {{ <{x}, {y}, {z}>, {}, {} }}",
                ball.support_radius, ball.strength
            ),
        }
        .ok();
    }
    match mode {
        PovMode::Shaded => writeln!(pov, "  {blob_finish}\n}}"),
        PovMode::Mask => writeln!(pov, "  pigment {{ rgb 1 }} {blob_finish}\n}}"),
        PovMode::Depth { max_distance } => {
            let c = camera.position;
            writeln!(
                pov,
                "  pigment {{ function {{ sqrt(pow(x - ({}), 2) + pow(y - ({}), 2) + pow(z - ({}), 2)) / {max_distance} }} \
                 color_map {{ [0 rgb 0] [1 rgb 1] }} }} {blob_finish}\n}}",
                c.x, c.y, c.z
            )
        }
    }
    .ok();
    Ok(pov)
}

/// True when a `povray` executable is on the PATH.
pub fn povray_available() -> bool {
    Command::new("povray").arg("--version").output().is_ok()
}

/// Renders `scene.pov` in `dir` to `output` (a file name inside `dir`) with POV-Ray, without
/// antialiasing for `spp = 1` and with 4-ray supersampling otherwise. Returns the wall seconds.
pub fn run_povray(
    dir: &Path,
    pov_source: &str,
    output: &str,
    settings: &RenderSettings,
    sixteen_bit_gray: bool,
    threads: usize,
) -> Result<f64> {
    let scene_path = dir.join("scene.pov");
    std::fs::write(&scene_path, pov_source).map_err(|source| Error::Io {
        path: scene_path.clone(),
        source,
    })?;
    let mut command = Command::new("povray");
    command
        .current_dir(dir)
        .arg("+Iscene.pov")
        .arg(format!("+O{output}"))
        .arg(format!("+W{}", settings.width))
        .arg(format!("+H{}", settings.height))
        .arg(format!("+WT{threads}"))
        .args([
            "-D",
            "-P",
            "-V",
            "-GS",
            "-GR",
            "-GW",
            "+FN",
            "Display_Gamma=1.0",
            "File_Gamma=1.0",
        ]);
    if sixteen_bit_gray {
        command.args(["+FN16", "Grayscale_Output=true"]);
    }
    if settings.spp > 1 {
        command.args(["+A0.0", "+AM1", "+R2"]);
    } else {
        command.arg("-A");
    }
    let start = std::time::Instant::now();
    let result = command.output().map_err(|source| Error::Io {
        path: "povray".into(),
        source,
    })?;
    let seconds = start.elapsed().as_secs_f64();
    if !result.status.success() {
        return Err(Error::Image {
            path: dir.join(output),
            reason: format!(
                "povray failed: {}",
                String::from_utf8_lossy(&result.stderr)
                    .lines()
                    .last()
                    .unwrap_or("")
            ),
        });
    }
    Ok(seconds)
}

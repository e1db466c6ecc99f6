//! Rust and WGSL struct layouts in lock-step: every struct the two share is parsed from the
//! shaders with naga and its size and member offsets compared with the Rust type's.

use metaray::bvh::BvhNode;
use metaray::model::Ball;
use metaray::scene::SwirlBall;
use metaray_gpu::build::LBVH_SHADER;
use metaray_gpu::context::{ANIMATE_SHADER, PATH_SHADER, TRACE_SHADER};
use metaray_gpu::layout::{
    AnimateParams, FrameParams, GpuCamera, GpuLight, LbvhParams, MortonParams, SortParams,
    TreeState,
};
use metaray_gpu::morton::MORTON_SHADER;
use metaray_gpu::sort::SORT_SHADER;
use std::mem::{offset_of, size_of};

/// (name, size, [(member, offset)]) of a struct in a WGSL module.
fn wgsl_struct(source: &str, name: &str) -> (u32, Vec<(String, u32)>) {
    let module = naga::front::wgsl::parse_str(source).expect("the WGSL parses");
    let mut layouter = naga::proc::Layouter::default();
    layouter
        .update(module.to_ctx())
        .expect("the WGSL types lay out");
    for (handle, ty) in module.types.iter() {
        if ty.name.as_deref() != Some(name) {
            continue;
        }
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("{name} is not a struct");
        };
        assert_eq!(layouter[handle].size, *span);
        return (
            *span,
            members
                .iter()
                .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                .collect(),
        );
    }
    panic!("struct {name} not found in the WGSL");
}

macro_rules! check_layout {
    ($source:expr, $wgsl:literal, $rust:ty, [$($wgsl_field:literal => $rust_field:ident),* $(,)?]) => {{
        let (size, members) = wgsl_struct($source, $wgsl);
        assert_eq!(size as usize, size_of::<$rust>(), "size of {}", $wgsl);
        let expected: Vec<(String, u32)> = vec![$(($wgsl_field.to_string(), offset_of!($rust, $rust_field) as u32)),*];
        assert_eq!(members, expected, "members of {}", $wgsl);
    }};
}

#[test]
fn layouts_match_wgsl() {
    check_layout!(TRACE_SHADER, "BvhNode", BvhNode, [
        "bounds_min" => bounds_min, "first" => first, "bounds_max" => bounds_max, "count" => count,
    ]);
    for source in [TRACE_SHADER, ANIMATE_SHADER] {
        check_layout!(source, "Ball", Ball, [
            "center" => center, "support_radius" => support_radius, "color" => color, "strength" => strength,
        ]);
    }
    check_layout!(TRACE_SHADER, "GpuCamera", GpuCamera, [
        "origin" => origin, "_pad0" => pad0, "forward" => forward, "_pad1" => pad1,
        "right" => right, "half_width" => half_width, "up" => up, "half_height" => half_height,
    ]);
    check_layout!(TRACE_SHADER, "GpuLight", GpuLight, [
        "position" => position, "_pad0" => pad0, "intensity" => intensity, "pick" => pick,
    ]);
    check_layout!(TRACE_SHADER, "FrameParams", FrameParams, [
        "camera_origin" => camera_origin, "width" => width,
        "camera_forward" => camera_forward, "height" => height,
        "camera_right" => camera_right, "half_width" => half_width,
        "camera_up" => camera_up, "half_height" => half_height,
        "sky_horizon" => sky_horizon, "background_kind" => background_kind,
        "sky_zenith" => sky_zenith, "spp" => spp,
        "ground_color0" => ground_color0, "ground_height" => ground_height,
        "ground_color1" => ground_color1, "ground_check_size" => ground_check_size,
        "ground_mirror" => ground_mirror, "has_ground" => has_ground,
        "light_count" => light_count, "view_distance" => view_distance,
        "threshold" => threshold, "kernel" => kernel,
        "epsilon_fraction" => epsilon_fraction, "relative_tolerance" => relative_tolerance,
        "max_depth" => max_depth, "output_mode" => output_mode,
        "ellipsoids" => ellipsoids, "band_first_row" => band_first_row,
        "specular" => specular, "shininess" => shininess, "mirror" => mirror,
        "transparency" => transparency, "ior" => ior, "ambient" => ambient,
        "band_rows" => band_rows, "aperture" => aperture,
        "sample_first" => sample_first, "sample_count" => sample_count, "loop_budget" => loop_budget, "focus_distance" => focus_distance,
        "absorption" => absorption, "path_seed" => path_seed, "path_material" => path_material,
        "path_alpha" => path_alpha, "path_clamp" => path_clamp, "ground_alpha" => ground_alpha,
        "min_ray_weight" => min_ray_weight, "sphere_light_first" => sphere_light_first,
        "moving" => moving, "camera_moving" => camera_moving,
        "camera_open" => camera_open, "camera_close" => camera_close,

    ]);
    check_layout!(TRACE_SHADER, "TreeState", TreeState, [
        "depth" => depth, "node_count" => node_count, "radix_depth" => radix_depth, "_pad0" => pad0,
        "epsilon" => epsilon, "tolerance" => tolerance, "camera_inside" => camera_inside, "_pad1" => pad1,
    ]);
    assert_eq!(
        size_of::<TreeState>() as u64,
        metaray_gpu::context::TREE_STATE_BYTES
    );
    check_layout!(ANIMATE_SHADER, "SwirlBall", SwirlBall, [
        "base" => base, "support_radius" => support_radius,
        "frequency" => frequency, "orbit_radius" => orbit_radius,
        "phase" => phase, "inclination" => inclination,
        "color" => color, "angular_speed" => angular_speed,
        "azimuth" => azimuth, "strength" => strength, "padding" => padding,
    ]);
    check_layout!(ANIMATE_SHADER, "AnimateParams", AnimateParams, [
        "time" => time, "count" => count, "row_length" => row_length, "_pad" => pad,
    ]);
}

/// The build stages' parameters: the Morton codes, the radix sort and the LBVH passes.
#[test]
fn build_stage_layouts_match_wgsl() {
    // The padding is an array in Rust and named words in WGSL: the size and the leading
    // members are compared.
    let (size, members) = wgsl_struct(MORTON_SHADER, "MortonParams");
    assert_eq!(size as usize, size_of::<MortonParams>());
    assert_eq!(
        members[0],
        ("count".into(), offset_of!(MortonParams, count) as u32)
    );
    check_layout!(SORT_SHADER, "SortParams", SortParams, [
        "count" => count, "shift" => shift, "blocks" => blocks, "scan_length" => scan_length,
    ]);
    let (size, members) = wgsl_struct(LBVH_SHADER, "BuildParams");
    assert_eq!(size as usize, size_of::<LbvhParams>());
    assert_eq!(
        members[..2],
        [
            ("count".to_string(), offset_of!(LbvhParams, count) as u32),
            (
                "leaf_size".to_string(),
                offset_of!(LbvhParams, leaf_size) as u32
            ),
        ]
    );
    let sort = wgsl_constants(SORT_SHADER);
    assert_eq!(sort.get("BLOCK"), Some(&(metaray_gpu::sort::BLOCK as f64)));
    assert_eq!(sort.get("RADIX"), Some(&(metaray_gpu::sort::RADIX as f64)));
}

/// The shader's named constants that evaluate to a number, by name.
fn wgsl_constants(source: &str) -> std::collections::HashMap<String, f64> {
    let module = naga::front::wgsl::parse_str(source).expect("the WGSL parses");
    module
        .constants
        .iter()
        .filter_map(|(_, constant)| {
            let value = match module.global_expressions[constant.init] {
                naga::Expression::Literal(naga::Literal::U32(v)) => v as f64,
                naga::Expression::Literal(naga::Literal::I32(v)) => v as f64,
                naga::Expression::Literal(naga::Literal::F32(v)) => v as f64,
                _ => return None,
            };
            Some((constant.name.clone()?, value))
        })
        .collect()
}

/// Constants the shaders repeat from the Rust side, compared by value (stack sizes derived from
/// them must be large enough).
#[test]
fn shared_constants_match_wgsl() {
    use metaray::bvh::MAX_DEPTH;
    use metaray::kernel::Kernel;
    use metaray::trace::{GAP_DEPTH, MAX_SECANT_STEPS, SWEEP_NODES, SWEEP_PENDING};
    use metaray_gpu::layout::*;
    let trace = wgsl_constants(TRACE_SHADER);
    let expected: Vec<(&str, f64)> = vec![
        ("MAX_DEPTH", MAX_DEPTH as f64),
        ("STACK_SIZE", (MAX_DEPTH + 1) as f64),
        ("SWEEP_NODES", SWEEP_NODES as f64),
        ("SWEEP_PENDING", SWEEP_PENDING as f64),
        ("SWEEP_ACTIVE", SWEEP_ACTIVE as f64),
        ("MAX_SECANT_STEPS", MAX_SECANT_STEPS as f64),
        ("GAP_DEPTH", GAP_DEPTH as f64),
        ("MAX_PENDING", MAX_PENDING as f64),
        (
            "STATUS_TRAVERSAL_OVERFLOW",
            STATUS_TRAVERSAL_OVERFLOW as f64,
        ),
        ("STATUS_PENDING_OVERFLOW", STATUS_PENDING_OVERFLOW as f64),
        ("STATUS_GAP_OVERFLOW", STATUS_GAP_OVERFLOW as f64),
        ("STATUS_LOOP_BUDGET", STATUS_LOOP_BUDGET as f64),
        ("STATUS_SWEEP_OVERFLOW", STATUS_SWEEP_OVERFLOW as f64),
        ("STATUS_ACTIVE_OVERFLOW", STATUS_ACTIVE_OVERFLOW as f64),
        ("KERNEL_POVRAY", Kernel::Povray as u32 as f64),
        ("KERNEL_WYVILL", Kernel::Wyvill as u32 as f64),
        ("KERNEL_WENDLAND", Kernel::Wendland as u32 as f64),
        ("KERNEL_CUBIC", Kernel::Cubic as u32 as f64),
        (
            "ELLIPSOID_FLOATS",
            (size_of::<metaray::model::Ellipsoid>() / size_of::<f32>()) as f64,
        ),
    ];
    for (name, value) in expected {
        assert_eq!(trace.get(name), Some(&value), "{name} in the trace shader");
    }
    assert!(
        trace["GAP_STACK"] >= (GAP_DEPTH + 1) as f64,
        "GAP_STACK too small"
    );
    let path = wgsl_constants(PATH_SHADER);
    use metaray::scene::MaterialKind;
    let expected: Vec<(&str, f64)> = vec![
        ("MATERIAL_DIFFUSE", MaterialKind::Diffuse as u32 as f64),
        ("MATERIAL_GLASS", MaterialKind::Glass as u32 as f64),
        ("MATERIAL_PLASTIC", MaterialKind::Plastic as u32 as f64),
        ("MATERIAL_METAL", MaterialKind::Metal as u32 as f64),
        (
            "ROULETTE_AFTER",
            metaray::integrator::path::ROULETTE_AFTER as f64,
        ),
        (
            "ROULETTE_FLOOR",
            metaray::integrator::path::ROULETTE_FLOOR as f64,
        ),
        (
            "POWER_HEURISTIC_RATIO_FROM",
            metaray::integrator::path::POWER_HEURISTIC_RATIO_FROM as f64,
        ),
        ("SMOOTH_ALPHA", metaray::shading::bsdf::SMOOTH_ALPHA as f64),
        ("BACKGROUND_SKY", BACKGROUND_SKY as f64),
        ("BACKGROUND_CONSTANT", BACKGROUND_CONSTANT as f64),
        ("BACKGROUND_MAP", BACKGROUND_MAP as f64),
        (
            "OUTPUT_SHADED_AND_GUIDES",
            metaray_gpu::layout::OUTPUT_SHADED_AND_GUIDES as f64,
        ),
        (
            "PERMUTE_MAX_WALK",
            metaray::integrator::PERMUTE_MAX_WALK as f64,
        ),
    ];
    for (name, value) in expected {
        assert_eq!(path.get(name), Some(&value), "{name} in the path shader");
    }
    let animate = wgsl_constants(ANIMATE_SHADER);
    assert_eq!(
        animate.get("DRIFT_AMPLITUDE"),
        Some(&(metaray::scene::DRIFT_AMPLITUDE as f64)),
        "DRIFT_AMPLITUDE in the animation shader"
    );
}

#[test]
fn shaders_validate() {
    for (name, source) in [
        ("trace", TRACE_SHADER),
        ("animate", ANIMATE_SHADER),
        ("morton", MORTON_SHADER),
        ("sort", SORT_SHADER),
        ("lbvh", LBVH_SHADER),
    ] {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

/// Every shader parses and validates with naga, without a device: the path integrator's too,
/// which compiles only on the first path-traced frame.
#[test]
fn the_shaders_validate() {
    for (name, source) in [("trace", TRACE_SHADER), ("path", PATH_SHADER)] {
        let module = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }
}

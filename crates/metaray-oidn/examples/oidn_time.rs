//! Times OIDN's `RT` filter on a 1280×720 frame under each quality, with and without the
//! guides' prefilters: `cargo run --release -p metaray-oidn --example oidn_time`.

use metaray_oidn::{load, Images, Quality};
use std::time::Instant;

fn main() {
    let oidn = load().unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let (width, height) = (1280, 720);
    let n = width * height * 3;
    let color: Vec<f32> = (0..n)
        .map(|i| ((i * 2_654_435_761) % 1000) as f32 / 1000.0)
        .collect();
    for (quality, prefilter, clean_aux) in [
        (Quality::High, Quality::High, true),
        (Quality::High, Quality::Fast, true),
        (Quality::High, Quality::High, false),
        (Quality::Balanced, Quality::Fast, true),
        (Quality::Balanced, Quality::Balanced, false),
        (Quality::Fast, Quality::Fast, false),
    ] {
        let mut best = f64::INFINITY;
        for _ in 0..2 {
            let mut albedo = vec![0.5; n];
            let mut normal: Vec<f32> = (0..width * height).flat_map(|_| [0.0, 0.0, 1.0]).collect();
            let mut output = vec![0.0; n];
            let mut images = Images {
                width,
                height,
                color: &color,
                albedo: Some(&mut albedo),
                normal: Some(&mut normal),
                clean_aux,
                quality,
                prefilter_quality: prefilter,
            };
            let t = Instant::now();
            oidn.denoise(&mut images, &mut output).expect("denoised");
            best = best.min(t.elapsed().as_secs_f64() * 1e3);
        }
        println!("{quality:?} prefilter {prefilter:?} clean_aux {clean_aux}: {best:.0} ms");
    }
}

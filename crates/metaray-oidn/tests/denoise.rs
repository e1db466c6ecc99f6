//! OIDN through the loader: a noisy image comes back closer to the clean one, and the sizes
//! are checked before OIDN sees them. Where OIDN is missing these pass only when it is not
//! required (`METARAY_REQUIRE_OIDN=1`, which `scripts/test.sh` sets after installing it).

use metaray_oidn::{load, Images};

fn oidn() -> Option<&'static metaray_oidn::Oidn> {
    match load() {
        Ok(oidn) => Some(oidn),
        Err(e) if std::env::var_os("METARAY_REQUIRE_OIDN").is_some() => {
            panic!("METARAY_REQUIRE_OIDN is set, but: {e}")
        }
        Err(e) => {
            eprintln!("skipped: {e}");
            None
        }
    }
}

/// A smooth image, and the same with a seeded noise of mean zero.
fn clean_and_noisy(width: usize, height: usize) -> (Vec<f32>, Vec<f32>) {
    let mut state = 0x2545_f491_u32;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as f32 / u32::MAX as f32 - 0.5
    };
    let mut clean = Vec::new();
    let mut noisy = Vec::new();
    for y in 0..height {
        for x in 0..width {
            let v = [x as f32 / width as f32, y as f32 / height as f32, 0.5];
            for c in v {
                clean.push(c);
                noisy.push((c + 0.6 * next()).max(0.0));
            }
        }
    }
    (clean, noisy)
}

fn mse(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn a_noisy_gradient_comes_back_near_the_clean_one() {
    let Some(oidn) = oidn() else { return };
    let (width, height) = (64, 48);
    let (clean, noisy) = clean_and_noisy(width, height);
    let mut albedo = vec![1.0; clean.len()];
    let mut normal: Vec<f32> = (0..width * height).flat_map(|_| [0.0, 0.0, 1.0]).collect();
    let mut output = vec![0.0; clean.len()];
    let mut images = Images {
        width,
        height,
        color: &noisy,
        albedo: Some(&mut albedo),
        normal: Some(&mut normal),
        clean_aux: true,
        quality: metaray_oidn::Quality::High,
        prefilter_quality: metaray_oidn::Quality::Fast,
    };
    oidn.denoise(&mut images, &mut output).expect("denoised");
    let (before, after) = (mse(&noisy, &clean), mse(&output, &clean));
    assert!(after < 0.25 * before, "mse {before} → {after}");
}

#[test]
fn images_of_the_wrong_size_are_refused_before_oidn_sees_them() {
    let Some(oidn) = oidn() else { return };
    let color = vec![0.5; 10 * 10 * 3];
    let mut output = vec![0.0; 10 * 9 * 3];
    let mut images = Images {
        width: 10,
        height: 10,
        color: &color,
        albedo: None,
        normal: None,
        clean_aux: false,
        quality: metaray_oidn::Quality::Fast,
        prefilter_quality: metaray_oidn::Quality::Fast,
    };
    let error = oidn.denoise(&mut images, &mut output).unwrap_err();
    assert!(
        error.to_string().contains("output image has 270 floats"),
        "{error}"
    );
}

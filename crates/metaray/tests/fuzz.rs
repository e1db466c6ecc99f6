//! Seeded mutations of every committed fixture and real file through every reader, in process:
//! truncations at many offsets, byte flips, huge counts spliced into headers, and gzip'd
//! variants. Each must give a valid result or a bad-input error naming the file; never a panic.
//! A budget of seconds per file keeps the suite short; the seeds make failures reproducible.

use metaray::particles::read_particles;
use metaray::scene::SplitMix64;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn fixtures() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut files = Vec::new();
    for folder in ["examples", "tests/data"] {
        for entry in std::fs::read_dir(root.join(folder)).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if !(name.ends_with(".toml") || name.ends_with(".md")) {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// The file name a mutation is written under: the fixture's own (so that the extension picks
/// the reader).
fn mutated_name(original: &Path) -> String {
    original.file_name().unwrap().to_string_lossy().into_owned()
}

/// Replaces the `k`-th run of ASCII digits with a huge number.
fn with_huge_count(bytes: &[u8], k: usize) -> Option<Vec<u8>> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < bytes.len().min(4096) {
        if bytes[i].is_ascii_digit() {
            let start = i;
            while i < bytes.len() && bytes[i].is_ascii_digit() {
                i += 1;
            }
            runs.push((start, i));
        } else {
            i += 1;
        }
    }
    let (start, end) = *runs.get(k % runs.len().max(1))?;
    let mut out = bytes[..start].to_vec();
    out.extend_from_slice(b"4000000000");
    out.extend_from_slice(&bytes[end..]);
    Some(out)
}

fn gunzip(bytes: &[u8]) -> Option<Vec<u8>> {
    use std::io::Read;
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return None;
    }
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .read_to_end(&mut out)
        .ok()?;
    Some(out)
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

#[test]
fn mutated_files_are_read_or_refused_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let budget = Duration::from_secs(
        std::env::var("METARAY_FUZZ_SECONDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(3),
    );
    let mut tried = 0usize;
    let mut refused = 0usize;
    for original in fixtures() {
        let pristine = std::fs::read(&original).unwrap();
        // A gzip'd fixture is mutated inside its compression too (then compressed again).
        let (plain, compressed) = match gunzip(&pristine) {
            Some(inner) => (inner, true),
            None => (pristine.clone(), false),
        };
        let name = mutated_name(&original);
        let path = dir.path().join(&name);
        let start = Instant::now();
        let mut rng = SplitMix64(0x6675_7a7a ^ plain.len() as u64);
        let mut case = 0usize;
        while start.elapsed() < budget {
            let mut bytes = plain.clone();
            let what = match case % 4 {
                0 => {
                    let cut = (rng.next_u64() as usize) % bytes.len().max(1);
                    bytes.truncate(cut);
                    format!("truncated at {cut}")
                }
                1 => {
                    let flips = 1 + (rng.next_u64() % 8) as usize;
                    for _ in 0..flips {
                        let at = (rng.next_u64() as usize) % bytes.len().max(1);
                        if let Some(b) = bytes.get_mut(at) {
                            *b ^= 1 << (rng.next_u64() % 8);
                        }
                    }
                    format!("{flips} bit flips")
                }
                2 => match with_huge_count(&bytes, rng.next_u64() as usize) {
                    Some(b) => {
                        bytes = b;
                        "a huge count".to_string()
                    }
                    None => "unchanged".to_string(),
                },
                _ => {
                    // Four bytes of a binary header set to all ones.
                    let at = (rng.next_u64() as usize) % bytes.len().clamp(1, 512);
                    for b in bytes.iter_mut().skip(at).take(4) {
                        *b = 0x7f;
                    }
                    format!("0x7f7f7f7f at {at}")
                }
            };
            let written = if compressed { gzip(&bytes) } else { bytes };
            std::fs::write(&path, &written).unwrap();
            let hook = std::panic::take_hook();
            std::panic::set_hook(Box::new(|_| {}));
            let outcome =
                std::panic::catch_unwind(|| read_particles(&path, None).map(|p| p.positions.len()));
            std::panic::set_hook(hook);
            match outcome {
                Err(_) => panic!("{name}, case {case} ({what}): the reader panicked"),
                Ok(Err(e)) => {
                    assert!(
                        e.is_bad_input(),
                        "{name}, case {case} ({what}): {e} is not bad input"
                    );
                    assert!(
                        e.to_string().contains(&name),
                        "{name}, case {case} ({what}): {e} does not name the file"
                    );
                    refused += 1;
                }
                Ok(Ok(_)) => {}
            }
            tried += 1;
            case += 1;
        }
    }
    println!("fuzz: {tried} mutated files, {refused} refused, none panicked");
    assert!(tried > 100, "the budget allowed only {tried} cases");
}

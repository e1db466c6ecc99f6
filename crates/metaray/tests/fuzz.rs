//! Seeded mutations of every committed fixture and real file through every reader, in process:
//! truncations at many offsets, byte flips, huge counts spliced into headers, and gzip'd
//! variants. Each must give a valid result or a bad-input error naming the file; never a panic.
//! The readers are the particle formats', the environment maps' (HDR, EXR) and the scene files'.
//! A fixed number of seeded cases per file (`METARAY_FUZZ_CASES`, 400 by default), so that every
//! machine runs the same cases and a failure names one that reproduces.

use metaray::particles::read_particles;
use metaray::random::SplitMix64;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn fixtures() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut files = Vec::new();
    for folder in ["examples", "tests/data"] {
        for entry in std::fs::read_dir(root.join(folder)).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if !name.ends_with(".md") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// What a file's reader makes of it, by its extension: an environment map's size, a scene
/// file's settings, or a particle file's particle count, each as text to compare.
fn read_any(path: &Path) -> metaray::Result<String> {
    let name = path.to_string_lossy();
    if name.ends_with(".hdr") || name.ends_with(".exr") {
        let map = metaray::light::environment::EnvironmentMap::read(path)?;
        let packed = map.packed();
        Ok(format!(
            "{:?} {:?}",
            map.size(),
            &packed[..packed.len().min(64)]
        ))
    } else if name.ends_with(".toml") {
        metaray::scene_file::SceneFile::read(path).map(|s| format!("{:?}", s.values.names_set()))
    } else if name.ends_with(".pvd") {
        metaray::particles::pvd::read(path).map(|e| e.len().to_string())
    } else {
        read_particles(path, None).map(|p| format!("{:?}", p))
    }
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
    let cases_per_file: usize = std::env::var("METARAY_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(400);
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
        let mut rng = SplitMix64(0x6675_7a7a ^ plain.len() as u64);
        for case in 0..cases_per_file {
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
            // (A panic prints its message through the default hook, then fails here with the
            // case that caused it.)
            let outcome = std::panic::catch_unwind(|| read_any(&path));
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
        }
    }
    println!("fuzz: {tried} mutated files, {refused} refused, none panicked");
}

/// Ends the writer of `fifo` that [`fifo_with`] started: the reader may have refused the file
/// before opening it, or stopped early, so the rest is drained from a reading end of our own.
fn finish(fifo: &Path, writer: std::thread::JoinHandle<()>) {
    use std::io::Read;
    use std::os::unix::fs::OpenOptionsExt;
    const O_NONBLOCK: i32 = 0o4000;
    let mut reader = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(O_NONBLOCK)
        .open(fifo)
        .unwrap();
    let mut buffer = vec![0u8; 1 << 16];
    let start = Instant::now();
    while !writer.is_finished() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{}: the writer never ended",
            fifo.display()
        );
        if !matches!(reader.read(&mut buffer), Ok(n) if n > 0) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    writer.join().unwrap();
}

/// Writes `bytes` into a new FIFO at `path` from a thread (which gives up when the reader
/// closes early), and returns the thread.
fn fifo_with(path: &Path, bytes: Vec<u8>) -> std::thread::JoinHandle<()> {
    let made = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(made.success(), "mkfifo {}", path.display());
    let path = path.to_path_buf();
    std::thread::spawn(move || {
        use std::io::Write;
        if let Ok(mut fifo) = std::fs::OpenOptions::new().write(true).open(&path) {
            let _ = fifo.write_all(&bytes);
        }
    })
}

/// A VTU whose 150 M points are zlib blocks of zeros (2.7 MB): the hostile trial's VTU bomb.
fn vtu_bomb() -> Vec<u8> {
    use std::io::Write;
    let bytes: u64 = 150_000_000 * 12;
    let block: u64 = 32_768;
    let blocks = bytes.div_ceil(block);
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    e.write_all(&vec![0u8; block as usize]).unwrap();
    let zeros = e.finish().unwrap();
    let mut out = b"<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n<UnstructuredGrid>\n<Piece NumberOfPoints=\"150000000\" NumberOfCells=\"0\">\n<Points>\n<DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/>\n</Points>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_".to_vec();
    for v in [blocks, block, bytes - (blocks - 1) * block] {
        out.extend(v.to_le_bytes());
    }
    for _ in 0..blocks {
        out.extend((zeros.len() as u64).to_le_bytes());
    }
    for _ in 0..blocks {
        out.extend(&zeros);
    }
    out.extend(b"\n</AppendedData>\n</VTKFile>\n");
    out
}

/// The memory cap of the stream tests: the library's budget, far below what the bombs declare.
const CAP: u64 = 64 << 20;

/// The hostile trial's reproducers (tests/corpus, and the VTU bomb made here): each refused as
/// bad input naming the file, read from disk and through a FIFO, under the cap.
#[test]
fn the_hostile_corpus_is_refused_from_files_and_fifos() {
    use metaray::particles::input::with_memory_budget;
    let dir = tempfile::tempdir().unwrap();
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let mut cases: Vec<(String, Vec<u8>)> = std::fs::read_dir(&corpus)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    cases.push(("bomb-150m-points.vtu".into(), vtu_bomb()));
    cases.sort();
    assert!(cases.len() >= 3);
    for (name, bytes) in cases {
        let file = dir.path().join(&name);
        std::fs::write(&file, &bytes).unwrap();
        let fifo = dir.path().join(format!("fifo-{name}"));
        let writer = fifo_with(&fifo, bytes);
        for path in [&file, &fifo] {
            // A scene file's reproducer is refused when its job is resolved.
            let read = with_memory_budget(CAP, || {
                if name.ends_with(".toml") {
                    metaray::scene_file::SceneFile::read(path).and_then(|scene| {
                        metaray::job::RenderJob::resolve(Some(&scene), &Default::default())
                            .map(|job| job.frames.len().to_string())
                    })
                } else {
                    read_any(path)
                }
            });
            let e = read.expect_err(&name);
            assert!(e.is_bad_input(), "{name}: {e}");
            let shown = e.to_string();
            assert!(shown.contains(&path.display().to_string()), "{shown}");
            assert!(shown.len() < 400, "{name}: {shown}");
        }
        finish(&fifo, writer);
    }
}

/// Every reader on a FIFO holding each fixture reads what it reads from the file (the input is
/// read once, not opened twice), and on /dev/zero and an endless FIFO stops with this file's
/// error under the cap.
#[test]
fn every_reader_on_a_fifo_and_on_dev_zero_under_a_memory_cap() {
    use metaray::particles::input::with_memory_budget;
    use metaray::particles::{format_named, FORMAT_NAMES};
    let dir = tempfile::tempdir().unwrap();
    for (k, original) in fixtures().into_iter().enumerate() {
        let name = original.file_name().unwrap().to_string_lossy().into_owned();
        let from_file = read_any(&original);
        let fifo = dir.path().join(format!("{k}-{name}"));
        let writer = fifo_with(&fifo, std::fs::read(&original).unwrap());
        let from_fifo = with_memory_budget(CAP, || read_any(&fifo));
        finish(&fifo, writer);
        match (from_file, from_fifo) {
            (Ok(a), Ok(b)) => assert!(a == b, "{name}: the FIFO read differs"),
            (Err(_), Err(e)) => assert!(e.is_bad_input(), "{name}: {e}"),
            (a, b) => panic!("{name}: file {:?}, FIFO {:?}", a.err(), b.err()),
        }
    }
    // /dev/zero as a map and as a scene file: refused after its first bytes.
    for name in ["zero.hdr", "zero.exr", "zero.toml"] {
        let link = dir.path().join(name);
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = with_memory_budget(CAP, || read_any(&link)).expect_err(name);
        assert!(
            e.is_bad_input() && e.to_string().contains(name),
            "{name}: {e}"
        );
    }
    for name in FORMAT_NAMES {
        let format = format_named(name);
        let zero = with_memory_budget(CAP, || read_particles(Path::new("/dev/zero"), format));
        let e = zero.expect_err(name);
        assert!(
            e.is_bad_input() && e.to_string().contains("/dev/zero"),
            "{name}: {e}"
        );
        // An endless stream of text that could start a file of any format.
        let endless = dir.path().join(format!("endless-{name}"));
        let made = std::process::Command::new("mkfifo")
            .arg(&endless)
            .status()
            .unwrap();
        assert!(made.success());
        let path = endless.clone();
        let writer = std::thread::spawn(move || {
            use std::io::Write;
            if let Ok(mut fifo) = std::fs::OpenOptions::new().write(true).open(&path) {
                let line = b"1 2 3 4 5 6 7 8\n".repeat(4096);
                while fifo.write_all(&line).is_ok() {}
            }
        });
        let e = with_memory_budget(CAP, || read_particles(&endless, format)).expect_err(name);
        assert!(e.is_bad_input(), "{name}: {e}");
        // The reader has closed its end: the endless writer's next write fails.
        writer.join().unwrap();
    }
}

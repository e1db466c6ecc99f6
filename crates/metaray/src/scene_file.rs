//! Scene files (`metaray render scene.toml`): every setting the table ([`crate::settings`])
//! gives a section and key, in one TOML file described in docs/scene-format.md. Unknown
//! sections and keys, and values of the wrong type, are errors naming the key and its line.

use crate::error::{Error, Result};
use crate::settings::{self, name, Name, Settings};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::de::{DeTable, DeValue, ValueDeserializer};
use toml::Spanned;

/// A scene file as read: its settings, and the line each was given on.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneFile {
    /// The file it was read from (names it in messages).
    pub path: PathBuf,
    /// Its settings; command-line flags and Python keywords override them.
    pub values: Settings,
    /// The line of each setting's key.
    pub lines: BTreeMap<&'static str, usize>,
}

/// How many bytes parsing a scene file's byte may take at most (measured: about 52 for an array
/// of numbers, the densest TOML).
pub const PARSED_BYTES_PER_BYTE: u64 = 64;

impl SceneFile {
    /// Reads and checks a scene file; a relative particle or environment-map path is taken from
    /// the scene file's folder (the output path, like `-o`, from the working directory).
    pub fn read(path: &Path) -> Result<SceneFile> {
        // Once and bounded, like a particle file: a FIFO or /dev/zero ends at the budget or its
        // first NUL byte, never at the machine's memory.
        let kind = crate::input::InputKind::SceneFile;
        // Parsed, a TOML file takes up to about 50 times its size (a 50 MB array of numbers
        // took 2.6 GB): the file may have a 64th of the budget.
        let budget = crate::budget::memory_budget();
        let bytes = crate::budget::with_memory_budget(budget / PARSED_BYTES_PER_BYTE, || {
            crate::input::read_input(path, crate::input::Expect::Text, kind)
        })?;
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            kind.error(
                path,
                format!("not UTF-8 text (at byte {})", e.valid_up_to()),
            )
        })?;
        let mut scene = SceneFile::parse(text, path)?;
        let base = path.parent().filter(|p| !p.as_os_str().is_empty());
        let files = [
            scene.values.particles.as_mut(),
            scene.values.environment_map.as_mut(),
        ];
        for file in files.into_iter().flatten() {
            if let (Some(base), true) = (base, file.is_relative()) {
                *file = base.join(&*file);
            }
        }
        Ok(scene)
    }

    /// Parses scene-file text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<SceneFile> {
        let mut scene = SceneFile {
            path: path.to_path_buf(),
            ..SceneFile::default()
        };
        let parse_error = |line: usize, reason: String| Error::Parse {
            path: path.to_path_buf(),
            line,
            reason,
        };
        let line_at = |offset: usize| 1 + text[..offset.min(text.len())].matches('\n').count();
        let root = DeTable::parse(text).map_err(|e| {
            parse_error(
                e.span().map_or(1, |s| line_at(s.start)),
                e.message().trim().replace('\n', " "),
            )
        })?;
        let sections = settings::sections();
        for (key, value) in in_file_order(root.get_ref()) {
            let name = key.get_ref().as_ref();
            let line = line_at(key.span().start);
            match value.get_ref() {
                DeValue::Table(table) if sections.contains(&name) => {
                    for (key, value) in in_file_order(table) {
                        scene.set(text, name, key, value)?;
                    }
                }
                // `ground = false`: no plane; `ground = true`: the default one.
                DeValue::Boolean(shown) if name == settings::name::ground.as_str() => {
                    if !shown {
                        scene.values.no_ground = Some(true);
                        scene.lines.insert(settings::name::no_ground.as_str(), line);
                    }
                }
                _ if settings::by_key("", name)
                    .is_some_and(|s| s.setting() != settings::name::no_ground) =>
                {
                    scene.set(text, "", key, value)?;
                }
                _ => {
                    let mut expected: Vec<String> =
                        sections.iter().map(|s| format!("`{s}`")).collect();
                    // (`ground` is a section and a key: named once.)
                    for key in settings::all()
                        .iter()
                        .filter(|s| s.in_scene_file() && s.section.is_empty())
                        .map(|s| format!("`{}`", s.key))
                    {
                        if !expected.contains(&key) {
                            expected.push(key);
                        }
                    }
                    return Err(parse_error(
                        line,
                        format!(
                            "unknown section or key `{name}`, expected one of {}",
                            expected.join(", ")
                        ),
                    ));
                }
            }
        }
        scene.check(text)?;
        Ok(scene)
    }

    /// Sets the setting of `key` in `section` from `value`.
    fn set(
        &mut self,
        text: &str,
        section: &str,
        key: &Spanned<toml::de::DeString<'_>>,
        value: &Spanned<DeValue<'_>>,
    ) -> Result<()> {
        let line_at = |offset: usize| 1 + text[..offset.min(text.len())].matches('\n').count();
        let key_name = key.get_ref().as_ref();
        let Some(spec) = settings::by_key(section, key_name) else {
            let known: Vec<String> = settings::all()
                .iter()
                .filter(|s| s.in_scene_file() && s.section == section)
                .map(|s| format!("`{}`", s.key))
                .collect();
            return Err(Error::Parse {
                path: self.path.clone(),
                line: line_at(key.span().start),
                reason: format!(
                    "unknown field `{key_name}`, expected one of {}",
                    known.join(", ")
                ),
            });
        };
        self.values
            .set_from(spec.name, ValueDeserializer::from(value.clone()))
            .map_err(|e| Error::Parse {
                path: self.path.clone(),
                line: line_at(e.span().unwrap_or(value.span()).start),
                reason: format!("{}: {}", spec.key, e.message().trim().replace('\n', " ")),
            })?;
        // A fixed-size value reads as many elements as it holds and ignores the rest: refuse
        // them, as the CLI and Python do (`position = [0, 14, 40, 7]`, three ground colours).
        if let Some((span, given, kept)) = self
            .values
            .value(spec.setting())
            .and_then(|kept| extra_elements(value, &kept))
        {
            return Err(Error::Parse {
                path: self.path.clone(),
                line: line_at(span.start),
                reason: format!(
                    "{}: an array of {given} elements where {kept} are expected",
                    spec.key
                ),
            });
        }
        self.lines.insert(spec.name, line_at(key.span().start));
        Ok(())
    }

    /// The checks across keys: a file or a demo, keyframes on distinct frames and finite.
    fn check(&self, text: &str) -> Result<()> {
        let error = |name: Name, reason: String| Error::Parse {
            path: self.path.clone(),
            line: self.lines.get(name.as_str()).copied().unwrap_or(1),
            reason,
        };
        if self.values.particles.is_some() && self.values.demo.is_some() {
            return Err(error(
                name::demo,
                "[particles] takes either file or demo, not both".into(),
            ));
        }
        let keyframes = self.values.keyframes.as_deref().unwrap_or_default();
        let mut frames: Vec<u32> = keyframes.iter().map(|k| k.frame).collect();
        frames.sort_unstable();
        if frames.windows(2).any(|w| w[0] == w[1]) {
            return Err(error(
                name::keyframes,
                "two camera keyframes have the same frame".into(),
            ));
        }
        // TOML has nan and inf: a keyframe holding one is refused at its own table.
        for (i, key) in keyframes.iter().enumerate() {
            let values = key
                .position
                .iter()
                .chain(&key.look_at)
                .chain(key.up.iter().flatten())
                .chain(&key.fov);
            if values.clone().any(|v| !v.is_finite()) {
                let line = text
                    .match_indices("[[camera.keyframes]]")
                    .nth(i)
                    .map_or(1, |(at, _)| 1 + text[..at].matches('\n').count());
                return Err(Error::Parse {
                    path: self.path.clone(),
                    line,
                    reason: format!(
                        "camera keyframe at frame {}: position, look_at, up and fov must be finite numbers",
                        key.frame
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Where `given` holds an array longer than what was kept of it: the array's span, its length
/// and the kept length.
fn extra_elements(
    given: &Spanned<DeValue<'_>>,
    kept: &toml::Value,
) -> Option<(std::ops::Range<usize>, usize, usize)> {
    match (given.get_ref(), kept) {
        (DeValue::Array(items), toml::Value::Array(kept)) => {
            if items.len() > kept.len() {
                return Some((given.span(), items.len(), kept.len()));
            }
            items
                .iter()
                .zip(kept)
                .find_map(|(g, k)| extra_elements(g, k))
        }
        (DeValue::Table(table), toml::Value::Table(kept)) => table.iter().find_map(|(key, g)| {
            kept.get(key.get_ref().as_ref())
                .and_then(|k| extra_elements(g, k))
        }),
        _ => None,
    }
}

/// A table's entries in the order the file gives them.
fn in_file_order<'t, 'i>(
    table: &'t DeTable<'i>,
) -> Vec<(
    &'t Spanned<toml::de::DeString<'i>>,
    &'t Spanned<DeValue<'i>>,
)> {
    let mut entries: Vec<_> = table.iter().collect();
    entries.sort_by_key(|(key, _)| key.span().start);
    entries
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_and_bad_values_name_their_line() {
        let path = Path::new("s.toml");
        let err = SceneFile::parse("[image]\nwidth = 64\nhieght = 48\n", path)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("s.toml:3:") && err.contains("hieght") && err.contains("`samples`"),
            "{err}"
        );
        let err = SceneFile::parse("[camera]\nfov = \"wide\"\n", path)
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("s.toml:2:") && err.contains("fov"), "{err}");
        let err = SceneFile::parse("[bogus]\n", path).unwrap_err().to_string();
        assert!(err.contains("bogus") && err.contains("`material`"), "{err}");
        let err = SceneFile::parse("[image]\nwidth = -3\n", path)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("s.toml:2:") && err.contains("width"),
            "{err}"
        );
        assert_eq!(
            SceneFile::parse("", path).unwrap(),
            SceneFile {
                path: path.into(),
                ..SceneFile::default()
            }
        );
        let off = SceneFile::parse("ground = false\n", path).unwrap();
        assert_eq!(off.values.no_ground, Some(true));
        let on = SceneFile::parse("ground = true\n[ground]\nheight = 2\n", path);
        assert!(on.is_err(), "a key given twice is TOML's error");
    }

    #[test]
    fn every_section_key_reaches_its_setting() {
        let text = "[particles]\ndemo = \"paper-3k\"\n[surface]\nkernel = \"wyvill\"\n\
                    [image]\nsamples = 4\n[ground]\nmirror = 0.5\ncolors = [[1, 0, 0], [0, 0, 1]]\n\
                    [[lights]]\nposition = [1, 2, 3]\n[material]\nior = 1.5\n";
        let scene = SceneFile::parse(text, Path::new("k.toml")).unwrap();
        let v = &scene.values;
        assert_eq!(v.demo.as_deref(), Some("paper-3k"));
        assert_eq!(v.kernel.as_deref(), Some("wyvill"));
        assert_eq!(v.spp, Some(4));
        assert_eq!(v.ground_mirror, Some(0.5));
        assert_eq!(v.ground_colors, Some([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]));
        assert_eq!(v.lights.as_ref().map(Vec::len), Some(1));
        assert_eq!(scene.lines["ior"], 13);
        let twice = "[[camera.keyframes]]\nframe = 1\nposition = [0,0,1]\nlook_at = [0,0,0]\n[[camera.keyframes]]\nframe = 1\nposition = [0,0,2]\nlook_at = [0,0,0]\n";
        let err = SceneFile::parse(twice, Path::new("k.toml")).unwrap_err();
        assert!(err.to_string().contains("same frame"), "{err}");
        let bad =
            "[[camera.keyframes]]\nframe = 1\nposition = [0,0,1]\nlook_at = [0,0,0]\nzoom = 2\n";
        let err = SceneFile::parse(bad, Path::new("k.toml")).unwrap_err();
        assert!(err.to_string().contains("zoom"), "{err}");
    }
}

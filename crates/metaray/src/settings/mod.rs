//! Every setting of a render, declared once (`table`): its name, scene-file section and key,
//! command-line flag, Python keyword, type, check, default and doc. The front ends read the
//! table instead of listing settings themselves:
//!
//! - the CLI builds its flags from it (`metaray-cli`), and parses each value with [`parse_flag`];
//! - a scene file's keys, and its unknown-key errors, come from it ([`crate::scene_file`]);
//! - the Python package maps its keywords through it, and its `.pyi` stub is printed by
//!   [`python_keywords`] and checked by a test;
//! - the docs' flag and key tables are printed by [`flag_table`] and [`key_table`]
//!   (`metaray settings`) and checked by a test;
//! - the viewer's Scene panel takes its labels and ranges from the entries with a `panel` range;
//! - the resolution of a job checks every value against its entry's [`Check`], and error
//!   messages name a setting by its flag ([`flag_of`]), key ([`scene_key`]) or keyword.
//!
//! Every front end turns what it was given into TOML's data model (`toml::Value`): a flag's
//! text through [`parse_flag`], a keyword's Python object, a scene file's value. [`Settings::set_from`]
//! then deserializes it into the setting's type, so that a value of the wrong type is refused
//! with the same words wherever it came from.

mod table;

pub use table::{default, name, Settings, SPH_WEIGHTS};
/// A setting's value in TOML's data model, as every front end gives it to [`Settings::set_from`].
pub use toml::Value;

use crate::scene::Scene;
use serde::{Deserialize, Serialize};

/// What kind of value a setting takes: how a flag's text is parsed, how the docs name the type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A real number.
    Number,
    /// A whole number ≥ 0.
    Count,
    /// Text.
    Text,
    /// One of these names.
    Choice(&'static [&'static str]),
    /// A file name.
    Path,
    /// Three numbers `x,y,z`.
    Vector,
    /// Three numbers `r,g,b`, each ≥ 0.
    Color,
    /// Two numbers `a,b` with a < b.
    Pair,
    /// Two colors.
    ColorPair,
    /// On when given (a flag without a value, `true` in a file).
    Switch,
    /// Point lights: `x,y,z` positions (a repeated flag, a list of triples) or tables with
    /// `position` and `intensity`, or `position`, `radius` and `radiance` (`[[lights]]`).
    Lights,
    /// Sphere lights: `x,y,z,radius,r,g,b` (a repeated flag, a list of seven numbers).
    SphereLights,
    /// Camera keyframes (`[[camera.keyframes]]`).
    Keyframes,
}

impl Kind {
    /// The type as the docs' key tables name it.
    pub fn type_name(self) -> &'static str {
        match self {
            Kind::Number => "number",
            Kind::Count => "integer",
            Kind::Text | Kind::Choice(_) => "string",
            Kind::Path => "path",
            Kind::Vector => "[x, y, z]",
            Kind::Color => "[r, g, b]",
            Kind::Pair => "[a, b]",
            Kind::ColorPair => "[[r, g, b], [r, g, b]]",
            Kind::Switch => "boolean",
            Kind::Lights | Kind::Keyframes => "tables",
            Kind::SphereLights => "[[x, y, z, radius, r, g, b]]",
        }
    }

    /// True when a flag of this kind may be given more than once.
    pub fn repeats(self) -> bool {
        matches!(self, Kind::Lights | Kind::SphereLights)
    }
}

pub use crate::error::shown;

/// The values a number setting accepts; the job's resolution refuses others with these words.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Check {
    /// Whatever the type takes.
    Any,
    /// Finite.
    Finite,
    /// Finite and > 0.
    Positive,
    /// Finite, from the first to the second.
    Between(f32, f32),
}

impl Check {
    /// Why `value` fails the check, or `None`.
    pub fn problem(self, value: f64) -> Option<String> {
        match self {
            Check::Any => None,
            Check::Finite if !value.is_finite() => Some("must be finite".into()),
            Check::Positive if !(value.is_finite() && value > 0.0) => {
                Some("must be a finite number > 0".into())
            }
            Check::Between(lo, hi)
                if !(value.is_finite() && (f64::from(lo)..=f64::from(hi)).contains(&value)) =>
            {
                Some(format!("must be between {} and {}", shown(lo), shown(hi)))
            }
            _ => None,
        }
    }
}

/// One setting: everything every front end needs to know about it.
#[derive(Clone, Copy)]
pub struct Spec {
    /// The setting's name (a field of [`Settings`]; clap's id; the name in errors).
    pub name: &'static str,
    /// Its scene-file section (`material`); empty for a top-level key, and with an empty `key`
    /// for a setting no scene file gives.
    pub section: &'static str,
    /// Its key in that section; empty when no scene file gives it.
    pub key: &'static str,
    /// Its command-line flag (`--ior`); empty when the CLI has none.
    pub flag: &'static str,
    /// A one-letter flag (`-o`).
    pub short: Option<char>,
    /// Another spelling of the flag, shown in help (`--max-memory`).
    pub alias: &'static str,
    /// Its Python keyword; empty when Python has none.
    pub keyword: &'static str,
    /// What a flag's value is called in help (`F`, `X,Y,Z`).
    pub value_name: &'static str,
    /// Its kind of value.
    pub kind: Kind,
    /// The values it accepts.
    pub check: Check,
    /// Its default, as the docs say it (it may depend on other settings).
    pub default: &'static str,
    /// One line for help and the docs.
    pub doc: &'static str,
    /// Settings that must be given with it (a flag's `requires`).
    pub requires: &'static [&'static str],
    /// Settings it cannot be given with.
    pub conflicts: &'static [&'static str],
    /// The scene field it sets, for a number the job copies into the scene as it is (and the
    /// viewer's panel changes).
    pub scene: Option<fn(&mut Scene) -> &mut f32>,
    /// The scene field it sets, for a value of another type (a colour, a name): sets it from a
    /// value of the setting's type, already checked.
    pub sets: Option<fn(&mut Scene, &toml::Value)>,
    /// The viewer's Scene panel shows it, from the first to the second.
    pub panel: Option<(f32, f32)>,
    /// The integrators it applies to, by name (empty: every one); given under another, the job
    /// is refused with [`Spec::otherwise`].
    pub integrators: &'static [&'static str],
    /// What the refusal says when the job's integrator is not among [`Spec::integrators`]
    /// (`{integrator}` stands for the job's).
    pub otherwise: &'static str,
    /// Under the path integrator, the materials it applies to, by name (empty: every one).
    pub materials: &'static [&'static str],
    /// Whether a value has the setting's type (the error says why not).
    pub accepts: fn(&toml::Value) -> Result<(), String>,
}

/// A setting's name. Only the table's exist ([`name`]: `name::ior`), so code cannot ask about
/// a setting that is not there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Name(&'static str);

impl Name {
    /// The name as the table spells it.
    pub fn as_str(self) -> &'static str {
        self.0
    }
}

impl std::fmt::Display for Name {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

impl Spec {
    /// Its name as a [`Name`].
    pub fn setting(&self) -> Name {
        Name(self.name)
    }

    /// An entry with nothing but a name: every table entry starts from it.
    pub const BLANK: Spec = Spec {
        name: "",
        section: "",
        key: "",
        flag: "",
        short: None,
        alias: "",
        keyword: "",
        value_name: "",
        kind: Kind::Number,
        check: Check::Any,
        default: "",
        doc: "",
        requires: &[],
        conflicts: &[],
        scene: None,
        sets: None,
        panel: None,
        integrators: &[],
        otherwise: "",
        materials: &[],
        accepts: |_| Ok(()),
    };

    /// True when a scene file may give it.
    pub fn in_scene_file(&self) -> bool {
        !self.key.is_empty()
    }

    /// The key as a message names it: `[image] samples`, `[[lights]]`, `ground` (top level).
    pub fn scene_key(&self) -> String {
        match (self.section, self.kind) {
            ("", Kind::Lights | Kind::Keyframes) => format!("[[{}]]", self.key),
            (section, Kind::Keyframes) => format!("[[{section}.{}]]", self.key),
            ("", _) => self.key.to_string(),
            (section, _) => format!("[{section}] {}", self.key),
        }
    }

    /// The doc with its default, as help and the docs show it.
    pub fn described(&self) -> String {
        let doc = self.doc.trim();
        match (self.default, self.kind) {
            ("", _) => doc.to_string(),
            (default, _) => format!("{doc}; default {default}"),
        }
    }
}

impl std::fmt::Debug for Spec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Spec").field("name", &self.name).finish()
    }
}

/// Every setting, in the order the docs list them.
pub fn all() -> &'static [Spec] {
    table::SPECS
}

/// The entry of `name`.
pub fn spec(name: &str) -> Option<&'static Spec> {
    all().iter().find(|s| s.name == name)
}

/// The entry of a scene file's `key` in `section` (`""` for the top level).
pub fn by_key(section: &str, key: &str) -> Option<&'static Spec> {
    all()
        .iter()
        .find(|s| s.in_scene_file() && s.section == section && s.key == key)
}

/// The entry of a Python keyword.
pub fn by_keyword(keyword: &str) -> Option<&'static Spec> {
    all()
        .iter()
        .find(|s| !s.keyword.is_empty() && s.keyword == keyword)
}

/// The scene file's sections, in the docs' order.
pub fn sections() -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    for spec in all() {
        if spec.in_scene_file() && !spec.section.is_empty() && !out.contains(&spec.section) {
            out.push(spec.section);
        }
    }
    out
}

/// The flag that sets `name` (its name with dashes when it has none).
pub fn flag_of(name: &str) -> String {
    match spec(name) {
        Some(s) if !s.flag.is_empty() => s.flag.to_string(),
        _ => format!("--{}", name.replace('_', "-")),
    }
}

/// The scene-file key of `name`, as a message names it (`[image] samples`).
pub fn scene_key(name: &str) -> String {
    match spec(name) {
        Some(s) if s.in_scene_file() => s.scene_key(),
        _ => name.to_string(),
    }
}

/// The Python keyword of `name` (its name when it has none).
pub fn keyword_of(name: &str) -> &str {
    match spec(name) {
        Some(s) if !s.keyword.is_empty() => s.keyword,
        _ => name,
    }
}

/// A light as the settings give it: a position (a `--light` flag, a Python triple), or a
/// `[[lights]]` table.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum LightEntry {
    /// A position; its intensity is 1/√n for n lights.
    Position([f32; 3]),
    /// A `[[lights]]` table.
    Table(LightTable),
}

/// By the value's shape, so that a table's error is the table's own (`unknown field
/// `radus``), not serde's "did not match any variant" of an untagged enum.
impl<'de> Deserialize<'de> for LightEntry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::value::{MapAccessDeserializer, SeqAccessDeserializer};
        struct Entry;
        impl<'de> serde::de::Visitor<'de> for Entry {
            type Value = LightEntry;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a position [x, y, z] or a light's table")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                seq: A,
            ) -> Result<LightEntry, A::Error> {
                <[f32; 3]>::deserialize(SeqAccessDeserializer::new(seq)).map(LightEntry::Position)
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<LightEntry, A::Error> {
                LightTable::deserialize(MapAccessDeserializer::new(map)).map(LightEntry::Table)
            }
        }
        d.deserialize_any(Entry)
    }
}

/// `[[lights]]`.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LightTable {
    /// Position.
    pub position: [f32; 3],
    /// Linear RGB intensity of a point light (default 1/√n in every channel for n lights).
    pub intensity: Option<[f32; 3]>,
    /// The radius of a sphere light (> 0; the path integrator's).
    pub radius: Option<f32>,
    /// The linear RGB radiance leaving a sphere light's surface.
    pub radiance: Option<[f32; 3]>,
}

/// `[[camera.keyframes]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraKeyframe {
    /// Frame number.
    pub frame: u32,
    /// Position.
    pub position: [f32; 3],
    /// Target.
    pub look_at: [f32; 3],
    /// Up direction (default: the camera's).
    pub up: Option<[f32; 3]>,
    /// Field of view (default: the camera's).
    pub fov: Option<f32>,
}

fn components<const N: usize>(text: &str) -> Result<[f32; N], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut out = [0.0; N];
    for (slot, part) in out.iter_mut().zip(&parts) {
        let v: f32 = part
            .parse()
            .map_err(|_| format!("'{part}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("'{part}' is not finite"));
        }
        *slot = v;
    }
    Ok(out)
}

fn floats(values: &[f32]) -> toml::Value {
    toml::Value::Array(
        values
            .iter()
            .map(|&v| toml::Value::Float(f64::from(v)))
            .collect(),
    )
}

/// A flag's text as a value of `spec`'s kind, checked against its type: the CLI's value parser.
pub fn parse_flag(spec: &Spec, text: &str) -> Result<toml::Value, String> {
    let value = match spec.kind {
        Kind::Number => toml::Value::Float(f64::from(
            text.trim().parse::<f32>().map_err(|e| e.to_string())?,
        )),
        Kind::Count => toml::Value::Integer(
            text.trim()
                .parse::<u64>()
                .map_err(|e| e.to_string())?
                .try_into()
                .map_err(|_| "too large".to_string())?,
        ),
        Kind::Text | Kind::Choice(_) | Kind::Path => toml::Value::String(text.to_string()),
        Kind::Vector | Kind::Lights => floats(&components::<3>(text)?),
        Kind::SphereLights => {
            let c = components::<7>(text)?;
            if c[3].is_nan() || c[3] <= 0.0 {
                return Err(format!("the radius {} must be > 0", c[3]));
            }
            if c[4..].iter().any(|&x| x < 0.0) {
                return Err("radiance components must be ≥ 0".into());
            }
            floats(&c)
        }
        Kind::Color => {
            let c = components::<3>(text)?;
            if c.iter().any(|&x| x < 0.0) {
                return Err("color components must be ≥ 0".into());
            }
            floats(&c)
        }
        Kind::Pair => {
            let [a, b] = components::<2>(text)?;
            if a >= b {
                return Err(format!("{a} is not below {b}"));
            }
            floats(&[a, b])
        }
        Kind::ColorPair | Kind::Keyframes | Kind::Switch => {
            return Err(format!("{} takes no value on the command line", spec.name))
        }
    };
    // A repeated flag's value is one item of the setting's list.
    if spec.kind.repeats() {
        (spec.accepts)(&toml::Value::Array(vec![value.clone()]))?;
    } else {
        (spec.accepts)(&value)?;
    }
    Ok(value)
}

/// The docs' table of command-line flags (README.md), one row per flag.
pub fn flag_table() -> String {
    let mut out = String::from("| flag | meaning |\n|---|---|\n");
    for spec in all().iter().filter(|s| !s.flag.is_empty()) {
        let mut flag = spec.flag.to_string();
        if let Some(c) = spec.short {
            flag = format!("-{c}`, `{flag}");
        }
        if !spec.value_name.is_empty() {
            flag = format!("{flag} {}", spec.value_name);
        }
        if !spec.alias.is_empty() {
            flag = format!("{flag}` (or `{}`)", spec.alias);
            out.push_str(&format!("| `{flag} | {} |\n", escape(&spec.described())));
        } else {
            out.push_str(&format!("| `{flag}` | {} |\n", escape(&spec.described())));
        }
    }
    out
}

/// The docs' table of a scene-file section's keys (docs/scene-format.md); `""` is the top level.
pub fn key_table(section: &str) -> String {
    let mut out = String::from("| key | type | flag | meaning |\n|---|---|---|---|\n");
    for spec in all()
        .iter()
        .filter(|s| s.in_scene_file() && s.section == section)
    {
        let flag = if spec.flag.is_empty() {
            String::new()
        } else {
            format!("`{}`", spec.flag)
        };
        out.push_str(&format!(
            "| `{}` | {} | {flag} | {} |\n",
            spec.key,
            escape(spec.kind.type_name()),
            escape(&spec.described())
        ));
    }
    out
}

/// The Python keywords of `metaray.render` as the `.pyi` stub declares them, one per line.
pub fn python_keywords() -> String {
    let mut out = String::new();
    for spec in all().iter().filter(|s| !s.keyword.is_empty()) {
        let ty = match spec.kind {
            Kind::Number => "Optional[float]",
            Kind::Count => "Optional[int]",
            Kind::Text | Kind::Choice(_) => "Optional[str]",
            Kind::Path => "Union[str, os.PathLike[str], None]",
            Kind::Vector | Kind::Color | Kind::Pair => "Optional[Sequence[float]]",
            Kind::ColorPair | Kind::Lights | Kind::SphereLights => {
                "Optional[Sequence[Sequence[float]]]"
            }
            Kind::Switch => "Optional[bool]",
            Kind::Keyframes => "Optional[Sequence[Dict[str, Any]]]",
        };
        // `ground` also takes "auto" and None/False.
        let ty = if spec.keyword == "ground" {
            "Union[str, float, bool, None]"
        } else {
            ty
        };
        out.push_str(&format!("    {}: {ty} = ...,\n", spec.keyword));
    }
    out
}

fn escape(text: &str) -> String {
    text.replace('|', "\\|")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A docs default as a number, if it is one: `0`, `24`, `1/255`.
    fn documented_number(text: &str) -> Option<f64> {
        let text = text.trim_matches('`');
        match text.split_once('/') {
            Some((a, b)) => Some(a.trim().parse::<f64>().ok()? / b.trim().parse::<f64>().ok()?),
            None => text.parse().ok(),
        }
    }

    /// The values the job uses when a setting is not given (`default`) are what the docs
    /// say, and every entry whose docs give a plain number declares its value.
    #[test]
    fn the_declared_values_are_the_documented_defaults() {
        let declared = default::all();
        for (name, value) in &declared {
            let spec = spec(name.as_str()).unwrap();
            let used = value
                .as_float()
                .or(value.as_integer().map(|i| i as f64))
                .unwrap();
            let documented = documented_number(spec.default).unwrap_or_else(|| {
                panic!("{name}: its docs default {:?} is no number", spec.default)
            });
            assert!(
                (used - documented).abs() <= 1e-6 * documented.abs().max(1.0),
                "{name}: the job uses {used}, the docs say {}",
                spec.default
            );
        }
        // Entries whose default is a plain number either declare it or leave it to the scene
        // (whose fields a job test checks against the docs).
        for spec in all() {
            if documented_number(spec.default).is_some()
                && spec.scene.is_none()
                && spec.sets.is_none()
            {
                assert!(
                    declared.iter().any(|(name, _)| name.as_str() == spec.name),
                    "{}: the docs give {} but the table declares no value",
                    spec.name,
                    spec.default
                );
            }
        }
    }

    #[test]
    fn names_flags_keys_and_keywords_are_unique() {
        let mut seen = std::collections::BTreeSet::new();
        for spec in all() {
            assert!(
                seen.insert(("name", spec.name.to_string())),
                "{}",
                spec.name
            );
            if !spec.flag.is_empty() {
                assert!(spec.flag.starts_with("--"), "{}", spec.flag);
                assert!(
                    seen.insert(("flag", spec.flag.to_string())),
                    "{}",
                    spec.flag
                );
            }
            if spec.in_scene_file() {
                let key = format!("{}.{}", spec.section, spec.key);
                assert!(seen.insert(("key", key)), "{}", spec.name);
            }
            if !spec.keyword.is_empty() {
                assert!(
                    seen.insert(("keyword", spec.keyword.into())),
                    "{}",
                    spec.name
                );
            }
            assert!(!spec.doc.trim().is_empty(), "{} has no doc", spec.name);
            for other in spec.requires.iter().chain(spec.conflicts) {
                assert!(super::spec(other).is_some(), "{} names {other}", spec.name);
            }
        }
    }

    #[test]
    fn every_value_is_checked_against_its_type() {
        let width = spec("width").unwrap();
        assert!(parse_flag(width, "64").is_ok());
        assert!(parse_flag(width, "-1")
            .unwrap_err()
            .contains("invalid digit"));
        assert!(parse_flag(width, "5000000000").is_err(), "u32 overflow");
        let fov = spec("fov").unwrap();
        assert_eq!(parse_flag(fov, "40").unwrap(), toml::Value::Float(40.0));
        assert!(parse_flag(spec("range").unwrap(), "1,0").is_err());
        assert!(parse_flag(spec("background").unwrap(), "1,-1,0").is_err());
        assert!(parse_flag(spec("camera_pos").unwrap(), "1,2").is_err());
        assert!(parse_flag(spec("lights").unwrap(), "5,30,10").is_ok());
        let mut settings = Settings::default();
        assert!(settings
            .set_from("width", toml::Value::String("wide".into()))
            .is_err());
        assert!(settings
            .set_from("width", toml::Value::Integer(64))
            .unwrap());
        assert!(!settings
            .set_from("nonsense", toml::Value::Integer(1))
            .unwrap());
        assert_eq!(settings.width, Some(64));
        assert_eq!(settings.value(name::width), Some(toml::Value::Integer(64)));
    }

    #[test]
    fn checks_name_the_accepted_values() {
        assert_eq!(Check::Between(0.0, 1.0).problem(0.5), None);
        assert_eq!(
            Check::Between(0.0, 1.0).problem(2.0).unwrap(),
            "must be between 0 and 1"
        );
        assert!(Check::Positive.problem(0.0).is_some());
        assert!(Check::Finite.problem(f64::NAN).is_some());
    }
}

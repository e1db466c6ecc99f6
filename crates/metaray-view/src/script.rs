//! `--script FILE`: input events replayed one after another, each once the view has settled (the
//! picture of the state before it fully rendered), so that a scripted session is reproducible.
//!
//! One event per line; `#` starts a comment:
//!
//! ```text
//! drag left 120 0      # a drag of (dx, dy) pixels with the left button: orbit
//! drag right 30 -10    # right or middle button: pan
//! wheel 2              # wheel lines: zoom in (negative: out)
//! key space            # space, left, right, f, s, d, q, escape
//! wait 3               # while playing: three frames further; paused: nothing
//! ```

use std::path::Path;

/// A mouse button of a drag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Button {
    /// Orbits.
    Left,
    /// Pans.
    Right,
    /// Pans.
    Middle,
}

/// A key the viewer answers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    /// Play or pause.
    Space,
    /// One frame back.
    Left,
    /// One frame on.
    Right,
    /// Frame everything.
    F,
    /// Save a screenshot.
    S,
    /// Denoise the accumulated path-traced view, or show it raw again.
    D,
    /// Quit.
    Q,
    /// Quit.
    Escape,
}

impl Key {
    /// Names, as a script writes them.
    pub const NAMES: [&'static str; 8] = ["space", "left", "right", "f", "s", "d", "q", "escape"];

    fn from_name(name: &str) -> Option<Key> {
        Some(match name {
            "space" => Key::Space,
            "left" => Key::Left,
            "right" => Key::Right,
            "f" => Key::F,
            "s" => Key::S,
            "d" => Key::D,
            "q" => Key::Q,
            "escape" | "esc" => Key::Escape,
            _ => return None,
        })
    }
}

/// One scripted input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// A drag of `(dx, dy)` pixels with a button held.
    Drag(Button, f32, f32),
    /// Wheel lines (positive: toward the scene).
    Wheel(f32),
    /// A key press.
    Key(Key),
    /// While playing, this many frames further.
    Wait(u32),
}

/// Reads a script; an error names the file, the line and what is wrong.
pub fn read(path: &Path) -> Result<Vec<Event>, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("--script {}: {e}", path.display()))?;
    parse(&text).map_err(|(line, reason)| format!("{}:{line}: {reason}", path.display()))
}

/// Parses a script's text; errors carry the line number.
pub fn parse(text: &str) -> Result<Vec<Event>, (usize, String)> {
    let mut events = Vec::new();
    for (index, line) in text.lines().enumerate() {
        let words: Vec<&str> = line
            .split('#')
            .next()
            .unwrap_or("")
            .split_whitespace()
            .collect();
        let number = |word: &str| -> Result<f32, (usize, String)> {
            word.parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| (index + 1, format!("'{word}' is not a finite number")))
        };
        let event = match words.as_slice() {
            [] => continue,
            ["drag", button, dx, dy] => {
                let button = match *button {
                    "left" => Button::Left,
                    "right" => Button::Right,
                    "middle" => Button::Middle,
                    other => {
                        return Err((
                            index + 1,
                            format!("unknown button '{other}' (expected left, right or middle)"),
                        ))
                    }
                };
                Event::Drag(button, number(dx)?, number(dy)?)
            }
            ["wheel", lines] => Event::Wheel(number(lines)?),
            ["key", name] => Event::Key(Key::from_name(name).ok_or_else(|| {
                (
                    index + 1,
                    format!(
                        "unknown key '{name}' (expected {})",
                        metaray::one_of(&Key::NAMES)
                    ),
                )
            })?),
            ["wait", frames] => Event::Wait(
                frames
                    .parse()
                    .map_err(|_| (index + 1, format!("'{frames}' is not a number of frames")))?,
            ),
            _ => {
                return Err((
                    index + 1,
                    format!(
                    "'{}' is not an event (drag BUTTON DX DY, wheel LINES, key NAME, wait FRAMES)",
                    line.trim()
                ),
                ))
            }
        };
        events.push(event);
    }
    Ok(events)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_parse_and_errors_name_the_line() {
        let events =
            parse("# orbit\ndrag left 120 -4\n\nwheel 2.5\nkey space # play\nwait 3\n").unwrap();
        assert_eq!(
            events,
            [
                Event::Drag(Button::Left, 120.0, -4.0),
                Event::Wheel(2.5),
                Event::Key(Key::Space),
                Event::Wait(3)
            ]
        );
        assert_eq!(parse("wheel 1\nkey tab\n").unwrap_err().0, 2);
        assert!(parse("drag up 1 2")
            .unwrap_err()
            .1
            .contains("unknown button 'up'"));
        assert!(parse("wheel nan").unwrap_err().1.contains("'nan'"));
        assert!(parse("jump 3").unwrap_err().1.contains("not an event"));
    }
}

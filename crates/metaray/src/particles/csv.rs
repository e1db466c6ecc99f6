//! CSV particles: a header row naming the columns `x,y,z,radius` and optionally `strength`
//! (default 1) and `r,g,b` (0–1, default white), in any order; `#` starts a comment line.

use crate::error::{Error, Result};
use crate::model::Ball;
use std::path::Path;

/// The registration of CSV files.
pub const FORMAT: super::FormatSpec = super::FormatSpec {
    name: "csv",
    extensions: &["csv"],
    description: "CSV: `x,y,z`, `radius` unless `--radius` or `--particle-radius` gives it, optional `strength`, `r,g,b`; other numeric columns kept by name",
    read: read_csv_particles,
    frames: None,
};

/// Reads balls from a CSV file.
pub fn read_csv(path: &Path) -> Result<Vec<Ball>> {
    read_text(path).and_then(|text| parse_csv(&text, path))
}

/// Reads a CSV file as particles: positions, the `radius`, `strength` and `r,g,b` columns where
/// the header has them, and its other numeric columns by name (`density`, `speed`, …), for
/// `--color-by`; a column holding anything but finite numbers is left out. Without a `radius`
/// column the radius comes from `--radius` or `--particle-radius`.
pub fn read_csv_particles(path: &Path) -> Result<super::Particles> {
    let text = read_text(path)?;
    let (balls, has_radius) = parse_rows(&text, path, false)?;
    let mut particles = super::particles_from_balls(&balls);
    if !has_radius {
        particles.attributes.retain(|a| a.name != "radius");
    }
    particles.attributes.extend(extra_columns(&text, path)?);
    Ok(particles)
}

/// The columns an ellipsoid reads ([`super::to_ball_set`]): a value that is not a finite
/// number there is refused with its line, not left out.
const SHAPE_COLUMNS: [&str; 7] = ["sx", "sy", "sz", "qw", "qx", "qy", "qz"];

fn extra_columns(text: &str, path: &Path) -> Result<Vec<super::Attribute>> {
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((_, header)) = rows.next() else {
        return Ok(Vec::new());
    };
    let names: Vec<String> = header
        .split(',')
        .map(|n| n.trim().to_ascii_lowercase())
        .collect();
    let known = ["x", "y", "z", "radius", "strength", "r", "g", "b"];
    let mut columns: Vec<Option<Vec<f32>>> = names
        .iter()
        .map(|n| (!known.contains(&n.as_str())).then(Vec::new))
        .collect();
    for (line, row) in rows {
        for ((field, column), name) in row
            .split(',')
            .map(str::trim)
            .zip(columns.iter_mut())
            .zip(&names)
        {
            if let Some(values) = column {
                match field.parse::<f32>() {
                    Ok(v) if v.is_finite() => values.push(v),
                    _ if SHAPE_COLUMNS.contains(&name.as_str()) => {
                        return Err(Error::Parse {
                            path: path.to_path_buf(),
                            line,
                            reason: format!("column '{name}': {field} is not a finite number"),
                        })
                    }
                    _ => *column = None,
                }
            }
        }
    }
    Ok(names
        .into_iter()
        .zip(columns)
        .filter_map(|(name, values)| values.map(|v| super::Attribute::scalar(name, v)))
        .collect())
}

fn read_text(path: &Path) -> Result<String> {
    let text = super::read_bytes(path, super::input::Expect::Text)?.to_vec();
    let text = String::from_utf8(text).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        line: 1 + e.as_bytes()[..e.utf8_error().valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count(),
        reason: "not UTF-8 text".into(),
    })?;
    Ok(text)
}

/// Parses CSV text; `path` is only used in error messages.
pub fn parse_csv(text: &str, path: &Path) -> Result<Vec<Ball>> {
    parse_rows(text, path, true).map(|(balls, _)| balls)
}

/// The rows of CSV text as balls, and whether the header has a `radius` column; without one
/// (allowed unless `require_radius`) each ball's radius is 1.
fn parse_rows(text: &str, path: &Path, require_radius: bool) -> Result<(Vec<Ball>, bool)> {
    let error = |line: usize, reason: String| Error::Parse {
        path: path.to_path_buf(),
        line,
        reason,
    };
    // Spreadsheet programs start UTF-8 CSV files with a byte-order mark.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (header_line, header) = lines
        .next()
        .ok_or_else(|| error(1, "empty file: expected a header row x,y,z,radius".into()))?;
    let names: Vec<String> = header
        .split(',')
        .map(|n| n.trim().to_ascii_lowercase())
        .collect();
    let column = |name: &str| names.iter().position(|n| n == name);
    let mut required = [0usize; 3];
    for (slot, name) in required.iter_mut().zip(["x", "y", "z"]) {
        *slot = column(name).ok_or_else(|| {
            error(
                header_line,
                format!("missing column '{name}' in header (need x,y,z and a radius column or --radius)"),
            )
        })?;
    }
    let radius = column("radius");
    if require_radius && radius.is_none() {
        return Err(error(
            header_line,
            "missing column 'radius' in header (need x,y,z,radius)".into(),
        ));
    }
    let strength = column("strength");
    let rgb = match (column("r"), column("g"), column("b")) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        (None, None, None) => None,
        _ => {
            return Err(error(
                header_line,
                "columns r,g,b must come together".into(),
            ))
        }
    };
    let mut balls = Vec::new();
    for (line, row) in lines {
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(error(
                line,
                format!("expected {} fields, found {}", names.len(), fields.len()),
            ));
        }
        let number = |index: usize| -> Result<f32> {
            let value: f32 = fields[index].parse().map_err(|_| {
                error(
                    line,
                    format!(
                        "column '{}': '{}' is not a number",
                        crate::error::quoted(&names[index]),
                        crate::error::quoted(fields[index])
                    ),
                )
            })?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(error(
                    line,
                    format!(
                        "column '{}': {} is not finite",
                        crate::error::quoted(&names[index]),
                        crate::error::quoted(fields[index])
                    ),
                ))
            }
        };
        let center = [
            number(required[0])?,
            number(required[1])?,
            number(required[2])?,
        ];
        let support_radius = radius.map(number).transpose()?.unwrap_or(1.0);
        if support_radius <= 0.0 {
            return Err(error(line, format!("radius {support_radius} must be > 0")));
        }
        let strength = strength.map(number).transpose()?.unwrap_or(1.0);
        let color = match rgb {
            Some([r, g, b]) => {
                let color = [number(r)?, number(g)?, number(b)?];
                if color.iter().any(|c| *c < 0.0) {
                    return Err(error(
                        line,
                        format!("color {color:?} has a negative component"),
                    ));
                }
                color
            }
            None => [1.0; 3],
        };
        let ball = Ball {
            center,
            support_radius,
            color,
            strength,
        };
        // The model's own checks (magnitudes, …), reported at this line.
        if let Err(Error::InvalidBall { reason, .. }) = ball.validate(balls.len()) {
            return Err(error(line, reason));
        }
        balls.push(ball);
    }
    Ok((balls, radius.is_some()))
}

/// Writes balls as CSV with every column (the inverse of [`read_csv`]).
pub fn to_csv(balls: &[Ball]) -> String {
    let mut out = String::from("x,y,z,radius,strength,r,g,b\n");
    for b in balls {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{}\n",
            b.center[0],
            b.center[1],
            b.center[2],
            b.support_radius,
            b.strength,
            b.color[0],
            b.color[1],
            b.color[2]
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_columns_in_any_order_and_reports_lines() {
        let p = Path::new("s.csv");
        let balls = parse_csv("# comment\nradius,x,y,z\n1,0,0,0\n\n2,1,2,3\n", p).unwrap();
        assert_eq!(balls.len(), 2);
        assert_eq!(balls[1].center, [1.0, 2.0, 3.0]);
        assert_eq!(balls[1].support_radius, 2.0);
        let err = parse_csv("x,y,z,radius\n0,0,0,1\n0,0,nan,1\n", p)
            .unwrap_err()
            .to_string();
        assert_eq!(err, "s.csv:3: column 'z': nan is not finite");
        let err = parse_csv("x,y,z\n", p).unwrap_err().to_string();
        assert!(err.starts_with("s.csv:1: missing column 'radius'"), "{err}");
        let err = parse_csv("x,y,z,radius\n0,0,0,-1\n", p)
            .unwrap_err()
            .to_string();
        assert_eq!(err, "s.csv:2: radius -1 must be > 0");
        let err = parse_csv("x,y,z,radius\n0,0,0\n", p)
            .unwrap_err()
            .to_string();
        assert_eq!(err, "s.csv:2: expected 4 fields, found 3");
        let round = parse_csv(&to_csv(&balls), p).unwrap();
        assert_eq!(round, balls);
    }
}

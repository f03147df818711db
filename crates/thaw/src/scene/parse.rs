//! Reading a scene file: TOML syntax, the format version, then the typed structure.

use super::{FORMAT_VERSION, Scene, SceneFile, validate};
use crate::error::SceneError;
use std::path::Path;

/// Read, parse and validate a scene file. Relative mesh paths start at the file's folder.
pub fn parse_scene_file(path: &Path) -> Result<Scene, SceneError> {
    let source = std::fs::read_to_string(path).map_err(|source| SceneError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let base = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| ".".into());
    parse_scene_str(&source, &path.display().to_string(), &base)
}

/// Parse and validate scene text. `origin` names it in messages; `base_dir` is where
/// relative mesh paths start.
pub fn parse_scene_str(source: &str, origin: &str, base_dir: &Path) -> Result<Scene, SceneError> {
    let table: toml::Table = toml::from_str(source).map_err(|e| parse_error(origin, &e))?;
    match table.get("format") {
        None => {
            return Err(SceneError::Parse {
                origin: origin.to_string(),
                message: format!(
                    "missing key `format`; a scene file starts with `format = {FORMAT_VERSION}`"
                ),
            });
        }
        Some(toml::Value::Integer(v)) if *v == i64::from(FORMAT_VERSION) => {}
        Some(other) => {
            return Err(SceneError::Version {
                origin: origin.to_string(),
                found: other.to_string(),
            });
        }
    }
    let file: SceneFile = toml::from_str(source).map_err(|e| parse_error(origin, &e))?;
    validate::validate(file, origin, base_dir)
}

fn parse_error(origin: &str, e: &toml::de::Error) -> SceneError {
    SceneError::Parse {
        origin: origin.to_string(),
        message: tidy(&e.to_string(), e.message()),
    }
}

/// toml's message is a location line, a source excerpt and serde's message. Keep the
/// location and excerpt; say serde's message in the scene file's words.
fn tidy(full: &str, message: &str) -> String {
    let full = full.trim_end();
    let message = message.trim_end();
    match full.strip_suffix(message) {
        Some(located) if !message.is_empty() => format!("{located}{}", in_scene_words(message)),
        _ => full.to_string(),
    }
}

/// Serde's vocabulary (field, map, sequence, f64, struct names) in TOML's (key, table,
/// array, number).
fn in_scene_words(message: &str) -> String {
    if let Some(rest) = message.strip_prefix("unknown field ") {
        return match rest.split_once(", expected ") {
            Some((key, allowed)) => format!(
                "unknown key {key}; the keys allowed here are {}",
                allowed
                    .strip_prefix("one of ")
                    .unwrap_or(allowed)
                    .replace(" or ", ", ")
            ),
            None => format!("unknown key {}", rest.replace(", there are no fields", "")),
        };
    }
    if let Some(rest) = message.strip_prefix("missing field ") {
        return format!("missing key {rest}");
    }
    if message == "invalid type: map, expected a sequence" {
        return "expected an array of tables; an object is written `[[object]]`, with two \
                brackets"
            .to_string();
    }
    let mut m = message.to_string();
    for (serde, scene) in [
        (
            "expected struct SimulationSpec",
            "expected the table [simulation]",
        ),
        ("expected struct AirSpec", "expected the table [air]"),
        ("expected struct GroundSpec", "expected the table [ground]"),
        (
            "expected struct ContainerSpec",
            "expected the table [container]",
        ),
        ("expected struct ObjectSpec", "expected an [[object]] table"),
        (
            "expected struct MaterialOverrides",
            "expected the table [materials]",
        ),
        (
            "expected struct MaterialOverride",
            "expected a [materials.NAME] table",
        ),
        ("expected struct RenderSpec", "expected the table [render]"),
        ("expected struct SceneFile", "expected a table"),
        ("expected f64", "expected a number"),
        ("expected u32", "expected a whole number >= 0"),
        ("expected a sequence", "expected an array"),
        ("invalid type: map", "invalid type: table"),
        ("invalid type: sequence", "invalid type: array"),
        ("unknown variant", "unknown value"),
    ] {
        m = m.replace(serde, scene);
    }
    // Any other struct (a table added later): drop the Rust type name.
    while let Some(at) = m.find("expected struct ") {
        let name_start = at + "expected struct ".len();
        let name_end = m[name_start..]
            .find(|c: char| !c.is_alphanumeric() && c != '_')
            .map_or(m.len(), |k| name_start + k);
        m.replace_range(at..name_end, "expected a table");
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_message(source: &str) -> String {
        match parse_scene_str(source, "test.toml", Path::new(".")) {
            Ok(_) => panic!("scene was accepted:\n{source}"),
            Err(e) => e.to_string(),
        }
    }

    const OBJECT: &str = "[[object]]\nshape = \"box\"\nmin = [0.0, 0.0, 0.0]\n\
                          max = [0.1, 0.1, 0.1]\nmaterial = \"ice\"\ntemperature = 263.15\n";

    #[test]
    fn unknown_key_names_key_line_and_allowed_keys() {
        let m = parse_message(&format!("format = 1\n{OBJECT}colour = \"blue\"\n"));
        assert!(m.contains("line 8"), "{m}");
        assert!(m.contains("unknown key `colour`"), "{m}");
        assert!(
            m.contains("the keys allowed here are `name`, `shape`"),
            "{m}"
        );
        assert!(!m.contains("field"), "{m}");
    }

    #[test]
    fn two_allowed_keys_are_listed_alike() {
        let m = parse_message(&format!(
            "format = 1\n[container]\nmin = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 1.0]\n\
             lid = true\n{OBJECT}"
        ));
        assert!(m.contains("line 5"), "{m}");
        assert!(
            m.contains("unknown key `lid`; the keys allowed here are `min`, `max`"),
            "{m}"
        );
    }

    #[test]
    fn serde_type_names_do_not_leak() {
        let m = parse_message(&format!("format = 1\nsimulation = 3\n{OBJECT}"));
        assert!(m.contains("expected the table [simulation]"), "{m}");
        assert!(!m.contains("SimulationSpec"), "{m}");
        let m = parse_message(&format!(
            "format = 1\n[simulation]\nduration = \"long\"\n{OBJECT}"
        ));
        assert!(m.contains("expected a number"), "{m}");
        assert!(!m.contains("f64"), "{m}");
    }

    #[test]
    fn unlisted_struct_names_become_tables() {
        assert_eq!(
            in_scene_words("invalid type: integer `3`, expected struct NewSpec"),
            "invalid type: integer `3`, expected a table"
        );
    }

    #[test]
    fn a_single_bracket_object_gets_a_hint() {
        let m = parse_message(&format!(
            "format = 1\n{}",
            OBJECT.replace("[[object]]", "[object]")
        ));
        assert!(m.contains("[[object]]"), "{m}");
        assert!(m.contains("line 2"), "{m}");
    }
}

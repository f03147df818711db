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
    let table: toml::Table = toml::from_str(source).map_err(|e| SceneError::Parse {
        origin: origin.to_string(),
        message: tidy(&e.to_string()),
    })?;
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
    let file: SceneFile = toml::from_str(source).map_err(|e| SceneError::Parse {
        origin: origin.to_string(),
        message: tidy(&e.to_string()),
    })?;
    validate::validate(file, origin, base_dir)
}

/// toml's messages span several lines with a source excerpt; keep them, trimmed.
fn tidy(message: &str) -> String {
    message.trim_end().to_string()
}

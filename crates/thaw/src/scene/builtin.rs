//! Built-in scenes, shipped as TOML files in `crates/thaw/scenes/` so that
//! `thaw scenes NAME` prints exactly what runs.

use super::{Scene, parse_scene_str};
use crate::error::SceneError;
use std::path::Path;

/// The scene `thaw run` runs when given none.
pub const DEFAULT_SCENE: &str = "ice-cube";

/// Name, one-line description and TOML source of every built-in scene.
pub const BUILTIN_SCENES: &[(&str, &str, &str)] = &[
    (
        "ice-cube",
        "a 4 cm ice cube at -10 °C on 10 °C ground in 20 °C room air (physical preset)",
        include_str!("../../scenes/ice-cube.toml"),
    ),
    (
        "hot-plate",
        "an ice block melting on an aluminium plate held at 60 °C",
        include_str!("../../scenes/hot-plate.toml"),
    ),
    (
        "snowman",
        "three snow spheres of decreasing size in 15 °C air on cold ground",
        include_str!("../../scenes/snowman.toml"),
    ),
    (
        "sunny-snowman",
        "the snowman of old snow in spring sunshine 40° high: its sunny side melts first",
        include_str!("../../scenes/sunny-snowman.toml"),
    ),
    (
        "dumbbell",
        "two ice blocks joined by a thin neck on 25 °C ground: the neck melts, the top falls",
        include_str!("../../scenes/dumbbell.toml"),
    ),
    (
        "dam-break",
        "a 10 cm x 20 cm water column collapsing in a tank (Martin & Moyce 1952)",
        include_str!("../../scenes/dam-break.toml"),
    ),
    (
        "ice-in-water",
        "a 4 cm ice cube at -5 °C floating and melting in a tank of 20 °C water",
        include_str!("../../scenes/ice-in-water.toml"),
    ),
    (
        "ice-in-glass",
        "two ice cubes at -10 °C floating and melting in 5 °C water in a glass in 25 °C air",
        include_str!("../../scenes/ice-in-glass.toml"),
    ),
    (
        "pond",
        "a shallow pond of 1 °C water freezing over from the top in -15 °C night air",
        include_str!("../../scenes/pond.toml"),
    ),
];

/// The TOML text of a built-in scene.
pub fn builtin_scene_source(name: &str) -> Result<&'static str, SceneError> {
    BUILTIN_SCENES
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, _, src)| *src)
        .ok_or_else(|| SceneError::UnknownBuiltin {
            name: name.to_string(),
            known: BUILTIN_SCENES
                .iter()
                .map(|(n, _, _)| *n)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Parse a built-in scene.
pub fn builtin_scene(name: &str) -> Result<Scene, SceneError> {
    let src = builtin_scene_source(name)?;
    parse_scene_str(src, &format!("builtin:{name}"), Path::new("."))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scene_parses() {
        for (name, _, _) in BUILTIN_SCENES {
            builtin_scene(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}

//! Range and consistency checks of a parsed scene, and resolution of its material table.

use super::{MaterialOverride, ObjectSpec, Scene, SceneFile, ShapeKind, object_display_name};
use crate::error::SceneError;
use crate::materials::{MaterialProperties, MaterialTable, Phase, sturm_snow_conductivity};
use std::path::Path;

/// The most frames a scene may write (`duration * frame_rate`); each is a file.
const MAX_FRAMES: f64 = 1e6;

struct Checker<'a> {
    origin: &'a str,
}

impl Checker<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            origin: self.origin.to_string(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn positive(&self, key: &str, v: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!("{v} is not valid; expected a finite value > 0 {unit}"),
            ))
        }
    }

    fn non_negative(&self, key: &str, v: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!("{v} is not valid; expected a finite value >= 0 {unit}"),
            ))
        }
    }

    fn finite3(&self, key: &str, v: [f64; 3]) -> Result<(), SceneError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(
                key,
                format!("{v:?} is not valid; expected three finite numbers"),
            ))
        }
    }

    fn range(&self, key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), SceneError> {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(())
        } else {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            Err(self.err(
                key,
                format!("{v} is out of range; expected {lo} to {hi}{unit}"),
            ))
        }
    }

    fn min_below_max(&self, key: &str, min: [f64; 3], max: [f64; 3]) -> Result<(), SceneError> {
        self.finite3(&format!("{key}.min"), min)?;
        self.finite3(&format!("{key}.max"), max)?;
        match (0..3).find(|&k| min[k] >= max[k]) {
            None => Ok(()),
            Some(k) => Err(self.err(
                format!("{key}.min"),
                format!(
                    "min = {min:?} must be below max = {max:?} in every component, but \
                     {axis}: {} is not below {}",
                    min[k],
                    max[k],
                    axis = ["x", "y", "z"][k]
                ),
            )),
        }
    }
}

pub(super) fn validate(
    file: SceneFile,
    origin: &str,
    base_dir: &Path,
) -> Result<Scene, SceneError> {
    let c = Checker { origin };
    let s = &file.simulation;
    c.positive("simulation.particle_spacing", s.particle_spacing, "m")?;
    c.positive("simulation.duration", s.duration, "s")?;
    c.positive("simulation.frame_rate", s.frame_rate, "frames per second")?;
    c.finite3("simulation.gravity", s.gravity)?;
    c.positive(
        "simulation.thermal_time_scale",
        s.thermal_time_scale,
        "(dimensionless)",
    )?;
    c.range(
        "simulation.heat_support",
        s.heat_support,
        1.5,
        6.0,
        "particle spacings",
    )?;
    c.positive("simulation.max_time_step", s.max_time_step, "s")?;
    c.positive("simulation.min_time_step", s.min_time_step, "s")?;
    if s.min_time_step > s.max_time_step {
        return Err(c.err(
            "simulation.min_time_step",
            format!(
                "{} s exceeds max_time_step = {} s; it must not",
                s.min_time_step, s.max_time_step
            ),
        ));
    }
    if s.checkpoint_every < 1 {
        return Err(c.err(
            "simulation.checkpoint_every",
            "must be at least 1 (frames between checkpoints)",
        ));
    }
    let frames = s.duration * s.frame_rate;
    if frames > MAX_FRAMES {
        return Err(c.err(
            "simulation.frame_rate",
            format!(
                "duration = {} s at frame_rate = {} would write {frames:.3e} frames; at most \
                 {MAX_FRAMES:.0} are allowed: lower frame_rate or duration",
                s.duration, s.frame_rate
            ),
        ));
    }
    c.positive("air.temperature", file.air.temperature, "K")?;
    if let Some(h) = file.air.heat_transfer_coefficient {
        c.non_negative("air.heat_transfer_coefficient", h, "W/(m^2 K)")?;
    }
    if let Some(g) = &file.ground {
        if !g.height.is_finite() {
            return Err(c.err("ground.height", "expected a finite height in m"));
        }
        c.positive("ground.temperature", g.temperature, "K")?;
        if let Some(h) = g.heat_transfer_coefficient {
            c.non_negative("ground.heat_transfer_coefficient", h, "W/(m^2 K)")?;
        }
    }
    if let Some(ct) = &file.container {
        c.min_below_max("container", ct.min, ct.max)?;
    }
    if let Some(r) = &file.render {
        if let Some(p) = r.position {
            c.finite3("render.position", p)?;
        }
        if let Some(t) = r.target {
            c.finite3("render.target", t)?;
        }
        if let Some(f) = r.field_of_view {
            c.range("render.field_of_view", f, 1.0, 170.0, "degrees")?;
        }
        if let (Some(p), Some(t)) = (r.position, r.target)
            && p == t
        {
            return Err(c.err("render.target", "must differ from render.position"));
        }
    }

    let materials = resolve_materials(&c, &file)?;

    if file.objects.is_empty() {
        return Err(c.err(
            "object",
            "the scene has no [[object]]; add at least one (shape = box | sphere | cylinder | mesh)",
        ));
    }
    for (i, o) in file.objects.iter().enumerate() {
        validate_object(&c, o, i, &file, &materials, base_dir)?;
    }

    Ok(Scene {
        file,
        origin: origin.to_string(),
        base_dir: base_dir.to_path_buf(),
        materials,
    })
}

fn validate_object(
    c: &Checker,
    o: &ObjectSpec,
    index: usize,
    file: &SceneFile,
    materials: &MaterialTable,
    base_dir: &Path,
) -> Result<(), SceneError> {
    let who = object_display_name(o, index);
    let key = |k: &str| format!("{who}.{k}");
    // Which geometric keys each shape takes.
    let present: [(&str, bool); 9] = [
        ("min", o.min.is_some()),
        ("max", o.max.is_some()),
        ("center", o.center.is_some()),
        ("radius", o.radius.is_some()),
        ("base", o.base.is_some()),
        ("top", o.top.is_some()),
        ("path", o.path.is_some()),
        ("scale", o.scale.is_some()),
        ("translation", o.translation.is_some()),
    ];
    let (required, optional): (&[&str], &[&str]) = match o.shape {
        ShapeKind::Box => (&["min", "max"], &[]),
        ShapeKind::Sphere => (&["center", "radius"], &[]),
        ShapeKind::Cylinder => (&["base", "top", "radius"], &[]),
        ShapeKind::Mesh => (&["path"], &["scale", "translation"]),
    };
    let shape_name = format!("{:?}", o.shape).to_lowercase();
    for (name, is_set) in present {
        let allowed = required.contains(&name) || optional.contains(&name);
        if is_set && !allowed {
            return Err(c.err(
                key(name),
                format!(
                    "not a key of shape = \"{shape_name}\"; it takes {}",
                    required
                        .iter()
                        .chain(optional)
                        .map(|k| format!("`{k}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        if !is_set && required.contains(&name) {
            return Err(c.err(
                key(name),
                format!("missing; shape = \"{shape_name}\" needs it"),
            ));
        }
    }
    match o.shape {
        ShapeKind::Box => {
            if let (Some(min), Some(max)) = (o.min, o.max) {
                c.min_below_max(&who, min, max)?;
            }
        }
        ShapeKind::Sphere => {
            if let Some(ctr) = o.center {
                c.finite3(&key("center"), ctr)?;
            }
        }
        ShapeKind::Cylinder => {
            if let (Some(b), Some(t)) = (o.base, o.top) {
                c.finite3(&key("base"), b)?;
                c.finite3(&key("top"), t)?;
                if b == t {
                    return Err(c.err(
                        key("top"),
                        "must differ from `base` (the axis has no length)",
                    ));
                }
            }
        }
        ShapeKind::Mesh => {
            if let Some(s) = o.scale {
                c.positive(&key("scale"), s, "(dimensionless)")?;
            }
            if let Some(t) = o.translation {
                c.finite3(&key("translation"), t)?;
            }
            if let Some(p) = &o.path {
                let full = base_dir.join(p);
                let problem = if full.is_dir() {
                    Some("is a folder, not a mesh file")
                } else if !full.is_file() {
                    Some("file not found")
                } else {
                    None
                };
                if let Some(problem) = problem {
                    let hint = if p.is_relative() {
                        " (a relative path starts at the scene file's folder)"
                    } else {
                        ""
                    };
                    return Err(SceneError::Mesh {
                        origin: c.origin.to_string(),
                        key: key("path"),
                        path: full,
                        message: format!("{problem}{hint}"),
                    });
                }
            }
        }
    }
    if let Some(r) = o.radius {
        c.positive(&key("radius"), r, "m")?;
    }
    c.positive(&key("temperature"), o.temperature, "K")?;
    let tm = materials.melting_point;
    match o.material {
        Phase::Ice | Phase::Snow if o.temperature > tm => {
            return Err(c.err(
                key("temperature"),
                format!(
                    "{} K is above the melting point {tm} K; {} must start at or below it",
                    o.temperature,
                    o.material.name()
                ),
            ));
        }
        Phase::Water if file.simulation.freezing && o.temperature < tm => {
            return Err(c.err(
                key("temperature"),
                format!(
                    "{} K is below the melting point {tm} K and freezing is on; water must start at or above it",
                    o.temperature
                ),
            ));
        }
        _ => {}
    }
    match (o.material, o.snow_content) {
        (Phase::Snow, Some(eta)) => c.range(&key("snow_content"), eta, 0.0, 1.0, "")?,
        (m, Some(_)) if m != Phase::Snow => {
            return Err(c.err(
                key("snow_content"),
                format!("only snow objects take it; this one is {}", m.name()),
            ));
        }
        _ => {}
    }
    if o.fixed && o.material == Phase::Water {
        return Err(c.err(
            key("fixed"),
            "water cannot be fixed; only solids (ice, snow, rigid)",
        ));
    }
    if o.fixed_temperature && o.material != Phase::Rigid {
        return Err(c.err(
            key("fixed_temperature"),
            format!(
                "only rigid objects can be held at a temperature; this one is {}",
                o.material.name()
            ),
        ));
    }
    if let Some(v) = o.velocity {
        c.finite3(&key("velocity"), v)?;
    }
    for (name, value, hi) in [
        ("friction", o.friction, 10.0),
        ("restitution", o.restitution, 1.0),
    ] {
        if let Some(v) = value {
            if o.material == Phase::Water {
                return Err(c.err(
                    key(name),
                    "water has no friction or restitution; only solids (ice, snow, rigid)",
                ));
            }
            c.range(&key(name), v, 0.0, hi, "")?;
        }
    }
    if let Some(name) = &o.body {
        if o.material == Phase::Water {
            return Err(c.err(
                key("body"),
                "water is not part of a rigid body; only solids (ice, snow, rigid)",
            ));
        }
        if name.is_empty() {
            return Err(c.err(key("body"), "must be a non-empty name"));
        }
        if let Some((j, other)) = file
            .objects
            .iter()
            .enumerate()
            .take(index)
            .find(|(_, p)| p.body.as_ref() == Some(name) && p.fixed != o.fixed)
        {
            return Err(c.err(
                key("fixed"),
                format!(
                    "{} is of body \"{name}\" too but has fixed = {}; the objects of one body \
                     are all fixed or none",
                    object_display_name(other, j),
                    other.fixed
                ),
            ));
        }
    }
    Ok(())
}

fn resolve_materials(c: &Checker, file: &SceneFile) -> Result<MaterialTable, SceneError> {
    let mut t = MaterialTable::preset(file.simulation.preset);
    let m = &file.materials;
    let entries: [(&str, &Option<MaterialOverride>); 4] = [
        ("ice", &m.ice),
        ("snow", &m.snow),
        ("water", &m.water),
        ("rigid", &m.rigid),
    ];
    for (name, over) in entries {
        let Some(over) = over else { continue };
        let key = |k: &str| format!("materials.{name}.{k}");
        if let Some(v) = over.density {
            c.positive(&key("density"), v, "kg/m^3")?;
        }
        if let Some(v) = over.specific_heat {
            c.positive(&key("specific_heat"), v, "J/(kg K)")?;
        }
        if let Some(v) = over.conductivity {
            c.non_negative(&key("conductivity"), v, "W/(m K)")?;
        }
        if let Some(v) = over.heat_transfer_coefficient {
            c.non_negative(&key("heat_transfer_coefficient"), v, "W/(m^2 K)")?;
        }
        if let Some(v) = over.thermal_diffusivity {
            c.positive(&key("thermal_diffusivity"), v, "m^2/s")?;
        }
        for (k, v) in [
            ("latent_heat", over.latent_heat),
            ("melting_point", over.melting_point),
        ] {
            if let Some(v) = v {
                if name != "ice" {
                    return Err(c.err(
                        key(k),
                        "set it under [materials.ice]; it applies to ice, snow and water alike",
                    ));
                }
                c.positive(&key(k), v, if k == "latent_heat" { "J/kg" } else { "K" })?;
            }
        }
        let target: &mut MaterialProperties = match name {
            "ice" => &mut t.ice,
            "snow" => &mut t.snow,
            "water" => &mut t.water,
            _ => &mut t.rigid,
        };
        if let Some(v) = over.density {
            target.density = v;
            if name == "snow" && over.conductivity.is_none() {
                target.conductivity = sturm_snow_conductivity(v);
            }
        }
        if let Some(v) = over.specific_heat {
            target.specific_heat = v;
        }
        if let Some(v) = over.conductivity {
            target.conductivity = v;
        }
        if let Some(v) = over.heat_transfer_coefficient {
            target.heat_transfer_coefficient = v;
        }
        if over.thermal_diffusivity.is_some() {
            target.thermal_diffusivity = over.thermal_diffusivity;
        }
        if name == "ice" {
            if let Some(v) = over.latent_heat {
                t.latent_heat = v;
            }
            if let Some(v) = over.melting_point {
                t.melting_point = v;
            }
        }
    }
    if let Some(h) = file.air.heat_transfer_coefficient {
        for p in [&mut t.ice, &mut t.snow, &mut t.water, &mut t.rigid] {
            p.heat_transfer_coefficient = h;
        }
    }
    Ok(t)
}

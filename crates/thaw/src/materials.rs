//! Material states, their properties, the two property presets, and the enthalpy curve
//! that turns a particle's specific enthalpy into its temperature and melted fraction.
//!
//! Specific enthalpy `e` (J/kg) is measured from solid water ice at the melting point
//! `T_m` (SPEC §3.5):
//! `e = c_solid (T - T_m)` below melting, `e = beta L` at `T_m`, `e = L + c_water (T - T_m)`
//! above. Rigid (non-melting) material uses `e = c_rigid (T - T_m)` with the same origin.

use serde::{Deserialize, Serialize};

/// The material state of a particle. The numeric values are those written to the `phase`
/// property of PLY frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Phase {
    #[default]
    Ice = 0,
    Snow = 1,
    Water = 2,
    Rigid = 3,
}

impl Phase {
    /// All phases, in the order of their codes.
    pub const ALL: [Phase; 4] = [Phase::Ice, Phase::Snow, Phase::Water, Phase::Rigid];

    /// The lower-case name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Ice => "ice",
            Phase::Snow => "snow",
            Phase::Water => "water",
            Phase::Rigid => "rigid",
        }
    }

    /// True for ice and snow: solid water that can melt.
    pub fn melts(self) -> bool {
        matches!(self, Phase::Ice | Phase::Snow)
    }

    /// True for every phase but water.
    pub fn is_solid(self) -> bool {
        self != Phase::Water
    }

    /// Decode a PLY phase code.
    pub fn from_code(code: u8) -> Option<Phase> {
        Phase::ALL.get(code as usize).copied()
    }
}

/// Which built-in set of material properties a scene starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Measured values of real ice, snow and water (SPEC §3, "physical" preset).
    #[default]
    Physical,
    /// The values of the original design notes (SPEC §3 table): notes' specific heats and
    /// their heat transfer coefficients (0.602, 0.1, 0.7 W/(m^2 K)).
    Seed,
}

/// Thermal and mechanical properties of one material.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaterialProperties {
    /// Rest density, kg/m^3.
    pub density: f64,
    /// Specific heat capacity, J/(kg K).
    pub specific_heat: f64,
    /// Thermal conductivity, W/(m K).
    pub conductivity: f64,
    /// Heat transfer coefficient to air (Newton's law), W/(m^2 K).
    pub heat_transfer_coefficient: f64,
    /// Thermal diffusivity used by the `seed` heat formulation, m^2/s. `None`: `k/(rho c)`.
    pub thermal_diffusivity: Option<f64>,
    /// Broadband shortwave albedo: the fraction of sunlight reflected, dimensionless.
    pub albedo: f64,
    /// Longwave (thermal infrared) emissivity, equal to the absorptivity (Kirchhoff),
    /// dimensionless.
    pub emissivity: f64,
}

impl MaterialProperties {
    /// Thermal diffusivity, m^2/s: the explicit value if set, else `k / (rho c)`.
    pub fn diffusivity(&self) -> f64 {
        self.thermal_diffusivity
            .unwrap_or(self.conductivity / (self.density * self.specific_heat))
    }

    /// Linear interpolation `(1 - t) a + t b` of every property.
    pub fn lerp(a: &MaterialProperties, b: &MaterialProperties, t: f64) -> MaterialProperties {
        let l = |x: f64, y: f64| (1.0 - t) * x + t * y;
        MaterialProperties {
            density: l(a.density, b.density),
            specific_heat: l(a.specific_heat, b.specific_heat),
            conductivity: l(a.conductivity, b.conductivity),
            heat_transfer_coefficient: l(a.heat_transfer_coefficient, b.heat_transfer_coefficient),
            albedo: l(a.albedo, b.albedo),
            emissivity: l(a.emissivity, b.emissivity),
            thermal_diffusivity: match (a.thermal_diffusivity, b.thermal_diffusivity) {
                (None, None) => None,
                _ => Some(l(a.diffusivity(), b.diffusivity())),
            },
        }
    }
}

/// Thermal conductivity of snow from its density, W/(m K).
/// Sturm et al. 1997, eq. 4: `k = 0.138 - 1.01 rho + 3.233 rho^2`, `rho` in g/cm^3,
/// fitted for 0.156 <= rho <= 0.6 g/cm^3 (clamped to that range here).
pub fn sturm_snow_conductivity(density: f64) -> f64 {
    let rho = (density / 1000.0).clamp(0.156, 0.6);
    0.138 - 1.01 * rho + 3.233 * rho * rho
}

/// Properties of every material of a scene, after the preset and the scene's overrides.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaterialTable {
    pub ice: MaterialProperties,
    /// Pure snow (snow content 1). A snow particle of content `eta` interpolates between
    /// this and `ice` (SPEC §3.3).
    pub snow: MaterialProperties,
    pub water: MaterialProperties,
    pub rigid: MaterialProperties,
    /// Specific latent heat of fusion of water ice, J/kg.
    pub latent_heat: f64,
    /// Melting point of water ice, K.
    pub melting_point: f64,
}

impl MaterialTable {
    /// The built-in properties of a preset.
    pub fn preset(preset: Preset) -> MaterialTable {
        let snow_density = 300.0;
        let physical = MaterialTable {
            ice: MaterialProperties {
                density: 917.0,
                specific_heat: 2050.0,
                conductivity: 2.22,
                heat_transfer_coefficient: 10.0,
                thermal_diffusivity: None,
                // Clean glacier ice, 0.34 to 0.51: Cuffey & Paterson 2010.
                albedo: 0.4,
                // Ice in the 8-14 um window, about 0.97: Hori et al. 2006.
                emissivity: 0.97,
            },
            snow: MaterialProperties {
                density: snow_density,
                specific_heat: 2090.0,
                conductivity: sturm_snow_conductivity(snow_density),
                heat_transfer_coefficient: 10.0,
                thermal_diffusivity: None,
                // Fresh dry snow, 0.75 to 0.98: Cuffey & Paterson 2010 (broadband 0.8 to
                // 0.9: Warren 1982). Snow of content 0.5 interpolates to 0.625, within old
                // snow's 0.46 to 0.85 in the same source.
                albedo: 0.85,
                // Snow in the 8-14 um window, about 0.99: Hori et al. 2006.
                emissivity: 0.99,
            },
            water: MaterialProperties {
                density: 1000.0,
                specific_heat: 4186.0,
                conductivity: 0.6,
                heat_transfer_coefficient: 10.0,
                thermal_diffusivity: None,
                // Calm water under a high sun, about 0.06 to 0.08: Payne 1972.
                albedo: 0.07,
                // Water in the 8-14 um window, 0.97 to 0.99: Masuda et al. 1988.
                emissivity: 0.97,
            },
            // Soda-lime glass: a cup, a plate, a stone-like solid.
            rigid: MaterialProperties {
                density: 2500.0,
                specific_heat: 840.0,
                conductivity: 1.0,
                heat_transfer_coefficient: 10.0,
                thermal_diffusivity: None,
                // A grey stone-like solid, rock and concrete 0.1 to 0.35: Oke 1987.
                albedo: 0.3,
                // Glass about 0.9 to 0.95: Incropera & DeWitt 2002.
                emissivity: 0.92,
            },
            latent_heat: 333_550.0,
            melting_point: 273.15,
        };
        match preset {
            Preset::Physical => physical,
            Preset::Seed => {
                let mut t = physical;
                t.water.heat_transfer_coefficient = 0.602;
                t.snow.heat_transfer_coefficient = 0.1;
                t.ice.heat_transfer_coefficient = 0.7;
                t.rigid.heat_transfer_coefficient = 0.7;
                t
            }
        }
    }

    /// Properties of a solid particle of the given phase; `snow_content` is used for snow.
    pub fn properties(&self, phase: Phase, snow_content: f64) -> MaterialProperties {
        match phase {
            Phase::Ice => self.ice,
            Phase::Snow => MaterialProperties::lerp(&self.ice, &self.snow, snow_content),
            Phase::Water => self.water,
            Phase::Rigid => self.rigid,
        }
    }

    /// The enthalpy curve of a particle that started as `origin` material with the given
    /// snow content. See [`EnthalpyCurve`].
    pub fn curve(&self, origin: Phase, snow_content: f64, freezing: bool) -> EnthalpyCurve {
        let solid = self.properties(origin, snow_content);
        EnthalpyCurve {
            melting_point: self.melting_point,
            latent_heat: self.latent_heat,
            solid_specific_heat: solid.specific_heat,
            liquid_specific_heat: self.water.specific_heat,
            melts: origin != Phase::Rigid,
            freezing,
        }
    }
}

/// The relation between specific enthalpy `e` (J/kg), temperature `T` (K) and melted
/// fraction `beta` of one particle (SPEC §3.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnthalpyCurve {
    /// `T_m`, K.
    pub melting_point: f64,
    /// `L`, J/kg.
    pub latent_heat: f64,
    /// Specific heat of the solid (ice, snow of its content, or rigid), J/(kg K).
    pub solid_specific_heat: f64,
    /// Specific heat of water, J/(kg K).
    pub liquid_specific_heat: f64,
    /// False for rigid material: `e = c (T - T_m)` everywhere, `beta = 0`.
    pub melts: bool,
    /// Whether water that gives up its latent heat freezes. Without freezing, water below
    /// `e = L` is supercooled liquid: `T = T_m + (e - L)/c_water`.
    pub freezing: bool,
}

impl EnthalpyCurve {
    /// Specific enthalpy of the particle in `phase` at temperature `t` with melted fraction
    /// `beta` (used only at the melting point).
    pub fn enthalpy(&self, phase: Phase, t: f64, beta: f64) -> f64 {
        let dt = t - self.melting_point;
        if !self.melts {
            return self.solid_specific_heat * dt;
        }
        match phase {
            Phase::Water => self.latent_heat + self.liquid_specific_heat * dt,
            _ if dt < 0.0 => self.solid_specific_heat * dt,
            _ if dt > 0.0 => self.latent_heat + self.liquid_specific_heat * dt,
            _ => beta.clamp(0.0, 1.0) * self.latent_heat,
        }
    }

    /// Temperature (K) and melted fraction of a particle in `phase` with enthalpy `e`.
    pub fn temperature_beta(&self, phase: Phase, e: f64) -> (f64, f64) {
        let tm = self.melting_point;
        if !self.melts {
            return (tm + e / self.solid_specific_heat, 0.0);
        }
        let l = self.latent_heat;
        if phase == Phase::Water && !self.freezing {
            return (tm + (e - l) / self.liquid_specific_heat, 1.0);
        }
        if e < 0.0 {
            (tm + e / self.solid_specific_heat, 0.0)
        } else if e <= l {
            (tm, e / l)
        } else {
            (tm + (e - l) / self.liquid_specific_heat, 1.0)
        }
    }

    /// The phase after a change of enthalpy: a melting solid becomes water at `beta = 1`
    /// (`e >= L`, SPEC §3.6); with freezing on, water becomes ice when it has given up all
    /// its latent heat (`e <= 0`). Between the two the phase keeps its history.
    pub fn phase_after(&self, phase: Phase, e: f64) -> Phase {
        if !self.melts {
            return phase;
        }
        match phase {
            Phase::Ice | Phase::Snow if e >= self.latent_heat => Phase::Water,
            Phase::Water if self.freezing && e <= 0.0 => Phase::Ice,
            p => p,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(freezing: bool) -> EnthalpyCurve {
        MaterialTable::preset(Preset::Physical).curve(Phase::Ice, 0.0, freezing)
    }

    #[test]
    fn enthalpy_round_trips_through_temperature() {
        let c = curve(true);
        for &(phase, t, beta) in &[
            (Phase::Ice, 250.0, 0.0),
            (Phase::Ice, 273.15, 0.4),
            (Phase::Water, 290.0, 1.0),
        ] {
            let e = c.enthalpy(phase, t, beta);
            let (t2, b2) = c.temperature_beta(phase, e);
            assert!((t2 - t).abs() < 1e-9, "{phase:?} {t} -> {t2}");
            assert!((b2 - beta).abs() < 1e-12);
        }
    }

    #[test]
    fn melting_point_holds_while_beta_rises() {
        let c = curve(false);
        let l = c.latent_heat;
        for k in 0..=10 {
            let e = l * k as f64 / 10.0;
            let (t, b) = c.temperature_beta(Phase::Ice, e);
            assert_eq!(t, c.melting_point);
            assert!((b - k as f64 / 10.0).abs() < 1e-12);
        }
        assert_eq!(c.phase_after(Phase::Ice, 0.999 * l), Phase::Ice);
        assert_eq!(c.phase_after(Phase::Ice, l), Phase::Water);
    }

    #[test]
    fn freezing_is_switchable() {
        assert_eq!(curve(true).phase_after(Phase::Water, -1.0), Phase::Ice);
        assert_eq!(curve(false).phase_after(Phase::Water, -1.0), Phase::Water);
        // Supercooled water without freezing follows the liquid branch.
        let c = curve(false);
        let (t, _) = c.temperature_beta(Phase::Water, c.latent_heat - c.liquid_specific_heat);
        assert!((t - (c.melting_point - 1.0)).abs() < 1e-9);
    }

    #[test]
    fn sturm_conductivity_in_published_range() {
        // Sturm 1997 fig. 5: about 0.1 W/(m K) at 0.3 g/cm^3, 0.5 at 0.55 g/cm^3.
        assert!((sturm_snow_conductivity(300.0) - 0.1259).abs() < 1e-3);
        assert!((sturm_snow_conductivity(550.0) - 0.564).abs() < 1e-2);
    }
}

//! The simulator's configuration file (TOML): geodetic origin, airframe, wind, vehicles.
//!
//! ```toml
//! origin = [40.2338, -111.6585, 1387.0]   # latitude, longitude (deg), altitude (m)
//! airframe = "configs/airframes/aerosonde.toml"   # optional; the built-in Aerosonde otherwise
//! [wind]
//! north = 0.0          # steady wind towards, m/s (NED)
//! east = 5.0
//! down = 0.0
//! turbulence = "light" # "none" | "light" | "moderate" (Dryden, low altitude)
//! seed = 1
//! [[vehicle]]          # vehicle i has system id i, in file order
//! north = 0.0
//! east = 0.0
//! altitude = 100.0     # above the origin
//! heading_deg = 0.0
//! airspeed = 25.0
//! ```

use serde::Deserialize;

use crate::vehicle::Start;
use crate::wind::Dryden;

/// A problem in the simulator's configuration, located.
pub type ConfigError = cotiming_mav::located::Located;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Turbulence {
    None,
    Light,
    Moderate,
}

impl Turbulence {
    pub fn dryden(self) -> Option<Dryden> {
        match self {
            Turbulence::None => None,
            Turbulence::Light => Some(Dryden::LIGHT),
            Turbulence::Moderate => Some(Dryden::MODERATE),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindConfig {
    #[serde(default)]
    pub north: f64,
    #[serde(default)]
    pub east: f64,
    #[serde(default)]
    pub down: f64,
    #[serde(default = "no_turbulence")]
    pub turbulence: Turbulence,
    #[serde(default)]
    pub seed: u64,
}

fn no_turbulence() -> Turbulence {
    Turbulence::None
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig {
            north: 0.0,
            east: 0.0,
            down: 0.0,
            turbulence: Turbulence::None,
            seed: 0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    north: f64,
    east: f64,
    altitude: f64,
    heading_deg: f64,
    airspeed: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    origin: Option<toml::Spanned<[f64; 3]>>,
    airframe: Option<String>,
    wind: Option<WindConfig>,
    #[serde(default)]
    vehicle: Vec<toml::Spanned<RawVehicle>>,
}

/// The simulation set-up.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Latitude, longitude (deg), altitude (m).
    pub origin: [f64; 3],
    pub airframe: Option<String>,
    pub wind: WindConfig,
    pub vehicles: Vec<Start>,
}

/// Provo, Utah: where the paper's flight tests flew.
pub const DEFAULT_ORIGIN: [f64; 3] = [40.2338, -111.6585, 1387.0];

impl Config {
    /// `n` vehicles 300 m apart, heading north, stacked 10 m apart from 100 m, at 25 m/s.
    pub fn default_for(n: usize) -> Config {
        Config {
            origin: DEFAULT_ORIGIN,
            airframe: None,
            wind: WindConfig::default(),
            vehicles: (0..n)
                .map(|i| Start {
                    north: 0.0,
                    east: 300.0 * i as f64,
                    altitude: 100.0 + 10.0 * i as f64,
                    heading: 0.0,
                    airspeed: 25.0,
                })
                .collect(),
        }
    }

    pub fn load(path: &std::path::Path) -> Result<Config, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::unreadable(&file, "configuration", &e))?;
        Config::parse(&text, &file)
    }

    pub fn parse(text: &str, file: &str) -> Result<Config, ConfigError> {
        let err = |offset: usize, msg: String| ConfigError::at(text, file, offset, msg);
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError::toml(text, file, &e))?;
        let origin = match &raw.origin {
            Some(o) => {
                let [lat, lon, alt] = *o.get_ref();
                if cotiming_mav::geodesy::Geodetic::new(lat, lon, alt).is_err() {
                    return Err(err(
                        o.span().start,
                        "origin is [latitude, longitude, altitude] in degrees and metres".into(),
                    ));
                }
                [lat, lon, alt]
            }
            None => DEFAULT_ORIGIN,
        };
        let wind = raw.wind.unwrap_or_default();
        if ![wind.north, wind.east, wind.down]
            .iter()
            .all(|x| x.is_finite() && x.abs() < 50.0)
        {
            return Err(err(
                0,
                "wind components must be finite and under 50 m/s".into(),
            ));
        }
        let mut vehicles = Vec::new();
        for v in &raw.vehicle {
            let r = v.get_ref();
            let at = v.span().start;
            let all = [r.north, r.east, r.altitude, r.heading_deg, r.airspeed];
            if all.iter().any(|x| !x.is_finite()) {
                return Err(err(at, "vehicle values must be finite".into()));
            }
            if !(r.airspeed >= 10.0 && r.airspeed <= 60.0) {
                return Err(err(
                    at,
                    format!("airspeed {} is outside 10..60 m/s", r.airspeed),
                ));
            }
            if !(r.altitude > 0.0 && r.altitude < 20_000.0) {
                return Err(err(
                    at,
                    "altitude must be above the origin and below 20 km".into(),
                ));
            }
            vehicles.push(Start {
                north: r.north,
                east: r.east,
                altitude: r.altitude,
                heading: r.heading_deg.to_radians(),
                airspeed: r.airspeed,
            });
        }
        if vehicles.len() > 250 {
            return Err(err(0, "at most 250 vehicles (MAVLink system ids)".into()));
        }
        Ok(Config {
            origin,
            airframe: raw.airframe,
            wind,
            vehicles,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_locates_errors() {
        let text = "origin = [40.0, -111.0, 1400.0]\n[wind]\neast = 5.0\nturbulence = \"light\"\n[[vehicle]]\nnorth = 1.0\neast = 2.0\naltitude = 100.0\nheading_deg = 90.0\nairspeed = 25.0\n";
        let c = Config::parse(text, "sim.toml").unwrap();
        assert_eq!(c.vehicles.len(), 1);
        assert_eq!(c.wind.turbulence, Turbulence::Light);
        assert!((c.vehicles[0].heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let e = Config::parse(
            &text.replace("airspeed = 25.0", "airspeed = 2.0"),
            "sim.toml",
        )
        .unwrap_err();
        assert_eq!((e.line, e.msg.contains("airspeed")), (5, true), "{e}");
        let e = Config::parse(
            &text.replace("east = 5.0", "east = 5.0\ngust = 1"),
            "sim.toml",
        )
        .unwrap_err();
        assert_eq!(e.line, 4, "{e}");
        let e = Config::parse("origin = [95.0, 0.0, 0.0]", "sim.toml").unwrap_err();
        assert!(e.msg.contains("origin"), "{e}");
    }
}

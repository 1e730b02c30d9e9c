//! The standard atmosphere (ISA, troposphere) as far as airspeed needs it: autopilots report
//! and take airspeed as equivalent airspeed (EAS, ArduPilot's `VFR_HUD.airspeed` and airspeed
//! commands), while ground speed, wind and paths are in true airspeed (TAS). At 1,500 m the
//! two differ by 7%.

/// Sea-level density (kg/m^3).
pub const RHO0: f64 = 1.225;

/// Density at `alt_amsl` metres (ISA troposphere, clamped to 0..11 km).
pub fn density(alt_amsl: f64) -> f64 {
    let h = if alt_amsl.is_finite() {
        alt_amsl.clamp(0.0, 11_000.0)
    } else {
        0.0
    };
    RHO0 * (1.0 - 2.255_77e-5 * h).powf(4.255_88)
}

/// EAS per unit of TAS at `alt_amsl`: `EAS = TAS * eas_per_tas`, `sqrt(rho / rho0)`.
pub fn eas_per_tas(alt_amsl: f64) -> f64 {
    (density(alt_amsl) / RHO0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isa_densities() {
        // ISA tables: 1.225 at sea level, 1.0581 at 1,500 m, 0.7364 at 5,000 m.
        assert!((density(0.0) - 1.225).abs() < 1e-12);
        assert!((density(1500.0) - 1.0581).abs() < 5e-4);
        assert!((density(5000.0) - 0.7364).abs() < 5e-4);
        assert!((eas_per_tas(1487.0) - 0.9300).abs() < 1e-3);
        assert_eq!(density(f64::NAN), RHO0);
    }
}

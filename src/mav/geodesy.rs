//! The local north/east/down frame of a geodetic origin on the WGS-84 ellipsoid.
//!
//! Positions go through Earth-centred Earth-fixed coordinates and the exact rotation at the
//! origin, so the local frame is the true tangent frame at any distance (a flat-earth
//! shortcut errs by metres over 10 km; this does not). Down is along the origin's ellipsoid
//! normal, so far from the origin "altitude" and "-down" differ by the Earth's curvature, as
//! they physically do.

/// WGS-84 semi-major axis (m).
pub const A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const F: f64 = 1.0 / 298.257_223_563;

const E2: f64 = F * (2.0 - F);

/// Wraps an angle to (-pi, pi]: headings and courses as the local frame uses them, whatever a
/// MAVLink message or a sum of turns gave.
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut r = a.rem_euclid(TAU);
    if r > PI {
        r -= TAU;
    }
    r
}

/// A geodetic position: latitude and longitude in degrees, height above the ellipsoid in m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GeodesyError {
    #[error("latitude {0} deg is not in [-90, 90]")]
    Latitude(f64),
    #[error("longitude {0} deg is not in [-180, 180]")]
    Longitude(f64),
    #[error("altitude {0} m is not finite or absurd")]
    Altitude(f64),
}

impl Geodetic {
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Result<Geodetic, GeodesyError> {
        if !(lat_deg.is_finite() && (-90.0..=90.0).contains(&lat_deg)) {
            return Err(GeodesyError::Latitude(lat_deg));
        }
        if !(lon_deg.is_finite() && (-180.0..=180.0).contains(&lon_deg)) {
            return Err(GeodesyError::Longitude(lon_deg));
        }
        if !(alt_m.is_finite() && alt_m.abs() < 1e6) {
            return Err(GeodesyError::Altitude(alt_m));
        }
        Ok(Geodetic {
            lat_deg,
            lon_deg,
            alt_m,
        })
    }

    /// Earth-centred, Earth-fixed coordinates (m).
    pub fn to_ecef(&self) -> [f64; 3] {
        let (sl, cl) = self.lat_deg.to_radians().sin_cos();
        let (so, co) = self.lon_deg.to_radians().sin_cos();
        let n = A / (1.0 - E2 * sl * sl).sqrt();
        [
            (n + self.alt_m) * cl * co,
            (n + self.alt_m) * cl * so,
            (n * (1.0 - E2) + self.alt_m) * sl,
        ]
    }

    /// From ECEF: Bowring's parametric-latitude formula as the first guess (good to ~1e-10 rad
    /// near the surface), refined by the fixed-point update of the latitude until it moves less
    /// than 1e-12 rad (its contraction factor is ~e^2 h / N, so one or two updates). The height
    /// comes from the projection onto the normal, which, unlike `r / cos(lat) - N`, stays
    /// accurate at the poles.
    pub fn from_ecef(p: [f64; 3]) -> Geodetic {
        let [x, y, z] = p;
        let lon = y.atan2(x);
        let r = (x * x + y * y).sqrt();
        let b = A * (1.0 - F);
        let ep2 = E2 / (1.0 - E2);
        let (st, ct) = (z * A).atan2(r * b).sin_cos();
        let mut lat = (z + ep2 * b * st * st * st).atan2(r - E2 * A * ct * ct * ct);
        for _ in 0..8 {
            let (sl, cl) = lat.sin_cos();
            let n = A / (1.0 - E2 * sl * sl).sqrt();
            let h = r * cl + z * sl - A * A / n;
            let next = z.atan2(r * (1.0 - E2 * n / (n + h)));
            let moved = (next - lat).abs();
            lat = next;
            if moved < 1e-12 {
                break;
            }
        }
        let (sl, cl) = lat.sin_cos();
        let h = r * cl + z * sl - A * (1.0 - E2 * sl * sl).sqrt();
        Geodetic {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_m: h,
        }
    }
}

/// The local NED frame at a geodetic origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: Geodetic,
    origin_ecef: [f64; 3],
    /// Rows: north, east, down unit vectors in ECEF.
    rot: [[f64; 3]; 3],
}

impl LocalFrame {
    pub fn new(origin: Geodetic) -> LocalFrame {
        let (sl, cl) = origin.lat_deg.to_radians().sin_cos();
        let (so, co) = origin.lon_deg.to_radians().sin_cos();
        LocalFrame {
            origin,
            origin_ecef: origin.to_ecef(),
            rot: [
                [-sl * co, -sl * so, cl],
                [-so, co, 0.0],
                [-cl * co, -cl * so, -sl],
            ],
        }
    }

    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// North, east, down (m) of a geodetic position.
    pub fn to_ned(&self, g: &Geodetic) -> [f64; 3] {
        let p = g.to_ecef();
        let d = [
            p[0] - self.origin_ecef[0],
            p[1] - self.origin_ecef[1],
            p[2] - self.origin_ecef[2],
        ];
        let r = &self.rot;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// The geodetic position of a local NED point.
    pub fn to_geodetic(&self, ned: [f64; 3]) -> Geodetic {
        let r = &self.rot;
        let o = &self.origin_ecef;
        let p = [
            o[0] + r[0][0] * ned[0] + r[1][0] * ned[1] + r[2][0] * ned[2],
            o[1] + r[0][1] * ned[0] + r[1][1] * ned[1] + r[2][1] * ned[2],
            o[2] + r[0][2] * ned[0] + r[1][2] * ned[1] + r[2][2] * ned[2],
        ];
        Geodetic::from_ecef(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn ecef_of_known_points() {
        let eq = Geodetic::new(0.0, 0.0, 0.0).unwrap().to_ecef();
        assert!((eq[0] - A).abs() < 1e-9 && eq[1].abs() < 1e-9 && eq[2].abs() < 1e-9);
        let pole = Geodetic::new(90.0, 0.0, 0.0).unwrap().to_ecef();
        let b = A * (1.0 - F);
        assert!((pole[2] - b).abs() < 1e-6, "{}", pole[2]);
    }

    #[test]
    fn a_kilometre_north_and_east() {
        // At 40 deg N, on the ellipsoid, a degree of latitude is 111,034.6 m and of longitude
        // 85,394.3 m.
        let f = LocalFrame::new(Geodetic::new(40.0, -111.0, 0.0).unwrap());
        let p = f.to_geodetic([1000.0, 0.0, 0.0]);
        assert!(
            ((p.lat_deg - 40.0) * 111_034.6 - 1000.0).abs() < 0.1,
            "{p:?}"
        );
        let q = f.to_geodetic([0.0, 1000.0, 0.0]);
        assert!(
            ((q.lon_deg + 111.0) * 85_394.3 - 1000.0).abs() < 0.2,
            "{q:?}"
        );
        // Ten kilometres out, the tangent plane stands ~7.8 m above the ellipsoid.
        let f = LocalFrame::new(Geodetic::new(40.0, -111.0, 1400.0).unwrap());
        let far = f.to_geodetic([10_000.0, 0.0, 0.0]);
        assert!((far.alt_m - 1400.0 - 7.85).abs() < 0.1, "{}", far.alt_m);
    }

    #[test]
    fn bad_coordinates_are_refused() {
        assert!(Geodetic::new(91.0, 0.0, 0.0).is_err());
        assert!(Geodetic::new(0.0, f64::NAN, 0.0).is_err());
        assert!(Geodetic::new(0.0, 0.0, 1e9).is_err());
    }

    proptest! {
        /// Geodetic -> ECEF (closed form) -> geodetic is the identity to a micrometre and 1e-12 deg,
        /// from below sea level to low orbit and at the poles.
        #[test]
        fn ecef_round_trip(lat in -90.0..=90.0f64, lon in -180.0..180.0f64,
                           alt in -1e4..1e5f64) {
            let g = Geodetic::new(lat, lon, alt).unwrap();
            let back = Geodetic::from_ecef(g.to_ecef());
            prop_assert!((back.lat_deg - lat).abs() < 1e-12, "{back:?} vs {g:?}");
            prop_assert!(lat.abs() > 89.999_999 || (back.lon_deg - lon).abs() < 1e-12,
                "{back:?} vs {g:?}");
            prop_assert!((back.alt_m - alt).abs() < 1e-6, "{back:?} vs {g:?}");
        }

        /// Round trips are exact to well under a millimetre anywhere within 100 km.
        #[test]
        fn round_trip(lat in -85.0..85.0f64, lon in -180.0..180.0f64, alt in -100.0..5000.0f64,
                      n in -1e5..1e5f64, e in -1e5..1e5f64, d in -3000.0..3000.0f64) {
            let f = LocalFrame::new(Geodetic::new(lat, lon, alt).unwrap());
            let g = f.to_geodetic([n, e, d]);
            let back = f.to_ned(&g);
            prop_assert!((back[0] - n).abs() < 1e-6 && (back[1] - e).abs() < 1e-6 && (back[2] - d).abs() < 1e-6,
                "{:?} vs {:?}", back, [n, e, d]);
        }
    }
}

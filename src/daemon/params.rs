//! The daemon's COOP_* parameters: the table a GCS reads and sets through the autopilot's
//! routing (PARAM_REQUEST_LIST / _READ / PARAM_SET, answered by PARAM_VALUE), its checks, and
//! the file that keeps the values over a restart.
//!
//! Pure: no IO here; the shell reads and writes the file's text.

use std::fmt::Write as _;

use cotiming_core::wpp;

/// One parameter: name (at most 16 characters, the MAVLink limit), range, meaning.
#[derive(Debug, Clone, Copy)]
pub struct Spec {
    /// Its index in [`SPECS`] (the constant code reads it by, checked at compile time).
    pub index: usize,
    pub name: &'static str,
    /// Built-in default (the Aerosonde on the bundled SITL: ground speeds with 5 m/s of room
    /// each side of its 15..35 m/s airspeed limits for wind, and a turn rate its 30 degree bank
    /// holds at 28 m/s with margin).
    pub default: f32,
    pub min: f64,
    pub max: f64,
    /// Integer-valued (sent as REAL32 like ArduPilot does, but refused when fractional).
    pub integer: bool,
    pub help: &'static str,
}

const fn spec(
    index: usize,
    name: &'static str,
    default: f32,
    min: f64,
    max: f64,
    integer: bool,
    help: &'static str,
) -> Spec {
    Spec {
        index,
        name,
        default,
        min,
        max,
        integer,
        help,
    }
}

/// Every parameter, in index order (PARAM_VALUE's param_index).
pub const SPECS: [Spec; 14] = [
    spec(
        TIMING,
        "COOP_TIMING",
        0.0,
        0.0,
        2.0,
        true,
        "timing kind: 0 simultaneous, 1 tight, 2 loose (documentation; DELTA/TAU decide)",
    ),
    spec(
        DELTA,
        "COOP_DELTA",
        0.0,
        0.0,
        86_400.0,
        false,
        "this UAV's window opens at Ts + DELTA (s)",
    ),
    spec(
        TAU,
        "COOP_TAU",
        0.0,
        0.0,
        86_400.0,
        false,
        "this UAV's window width (s); 0 for an exact time",
    ),
    spec(
        KAPPA,
        "COOP_KAPPA",
        wpp::DEFAULT_KAPPA as f32,
        0.0,
        1.0,
        false,
        "weight of fuel against threat exposure",
    ),
    spec(
        K,
        "COOP_K",
        wpp::DEFAULT_K_PATHS as f32,
        1.0,
        100.0,
        true,
        "candidate paths in the coordination function",
    ),
    spec(
        C_THREAT,
        "COOP_C_THREAT",
        wpp::DEFAULT_C_THREAT as f32,
        0.0,
        1e15,
        false,
        "threat cost constant (c_threat * I / v)",
    ),
    spec(
        C_FUEL,
        "COOP_C_FUEL",
        wpp::DEFAULT_C_FUEL as f32,
        0.0,
        1e3,
        false,
        "fuel cost constant (c_fuel * v * L)",
    ),
    spec(
        V_MIN,
        "COOP_V_MIN",
        20.0,
        5.0,
        80.0,
        false,
        "slowest ground speed a plan may ask for (m/s)",
    ),
    spec(
        V_MAX,
        "COOP_V_MAX",
        28.0,
        5.0,
        80.0,
        false,
        "fastest ground speed a plan may ask for (m/s)",
    ),
    spec(
        TURN_RATE,
        "COOP_TURN_RATE",
        8.0,
        1.0,
        60.0,
        false,
        "turn-rate limit of planned paths (deg/s)",
    ),
    spec(
        TS_MIN,
        "COOP_TS_MIN",
        0.0,
        0.0,
        86_400.0,
        false,
        "earliest Ts, in seconds after MISSION_START",
    ),
    spec(
        ACC_RAD,
        "COOP_ACC_RAD",
        30.0,
        1.0,
        1000.0,
        false,
        "acceptance radius at the target when the mission item gives none (m)",
    ),
    spec(
        END,
        "COOP_END",
        0.0,
        0.0,
        2.0,
        true,
        "at the arrival: 0 LOITER at the target, 1 RTL, 2 AUTO (the autopilot's mission)",
    ),
    spec(
        MARGIN,
        "COOP_MARGIN",
        wpp::DEFAULT_MARGIN_M as f32,
        0.0,
        1000.0,
        false,
        "clearance planned paths keep from the fence's edges and keep-out zones, for tracking error (m)",
    ),
];

// Each spec sits at the index its constant names, so `p.get(V_MIN)` reads COOP_V_MIN: a
// table edited out of step with the constants does not compile.
const _: () = {
    let mut i = 0;
    while i < SPECS.len() {
        assert!(
            SPECS[i].index == i,
            "SPECS is out of step with its index constants"
        );
        i += 1;
    }
};

/// The values, in `SPECS` order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoopParams {
    pub values: [f32; SPECS.len()],
}

/// Index constants, so code reads `p.get(V_MIN)`.
pub const TIMING: usize = 0;
pub const DELTA: usize = 1;
pub const TAU: usize = 2;
pub const KAPPA: usize = 3;
pub const K: usize = 4;
pub const C_THREAT: usize = 5;
pub const C_FUEL: usize = 6;
pub const V_MIN: usize = 7;
pub const V_MAX: usize = 8;
pub const TURN_RATE: usize = 9;
pub const TS_MIN: usize = 10;
pub const ACC_RAD: usize = 11;
pub const END: usize = 12;
pub const MARGIN: usize = 13;

/// Parameters there were, and what replaced them: refused in a PARAM_SET or the
/// configuration's `[params]` with that said; skipped (and said) in a params file written
/// before, so an old file still loads.
pub const RETIRED: &[(&str, &str)] = &[(
    "COOP_TEAM",
    "the team's members are [team] members in the configuration (ids 1-250), no longer a \
     24-bit parameter",
)];

/// Why a value was refused: said back to the GCS as STATUSTEXT.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("{name} is retired: {why}")]
    Retired {
        name: &'static str,
        why: &'static str,
    },
    #[error("{name}: {value} is not a number")]
    NotFinite { name: &'static str, value: f32 },
    #[error("{name}: {value} is outside {min}..{max}")]
    OutOfRange {
        name: &'static str,
        value: f32,
        min: f64,
        max: f64,
    },
    #[error("{name}: {value} must be a whole number")]
    NotInteger { name: &'static str, value: f32 },
    #[error("{name}: {value} would put COOP_V_MIN above COOP_V_MAX")]
    SpeedOrder { name: &'static str, value: f32 },
    #[error("{file}:{line}: {msg}")]
    File {
        file: String,
        line: usize,
        msg: String,
    },
}

impl Default for CoopParams {
    fn default() -> Self {
        CoopParams {
            values: SPECS.map(|s| s.default),
        }
    }
}

impl CoopParams {
    pub fn get(&self, i: usize) -> f64 {
        self.values[i] as f64
    }

    pub fn index(name: &str) -> Option<usize> {
        SPECS.iter().position(|s| s.name == name)
    }

    /// Sets `name` to `value` after the checks; the table is unchanged on error.
    pub fn set(&mut self, name: &str, value: f32) -> Result<usize, ParamError> {
        let i = check(name, value)?;
        let mut next = *self;
        next.values[i] = value;
        next.check_order(SPECS[i].name, value)?;
        *self = next;
        Ok(i)
    }

    /// The checks between parameters (V_MIN <= V_MAX), blaming `name = value`.
    fn check_order(&self, name: &'static str, value: f32) -> Result<(), ParamError> {
        if self.values[V_MIN] > self.values[V_MAX] {
            return Err(ParamError::SpeedOrder { name, value });
        }
        Ok(())
    }

    /// Sets several values at once (a file, a config table): each is checked on its own, and
    /// the checks between parameters are made on the result, so the order of the values does
    /// not matter. On error, the index of the offending value and why; the table is unchanged.
    pub fn set_all<'a>(
        &mut self,
        values: impl IntoIterator<Item = (&'a str, f32)>,
    ) -> Result<(), (usize, ParamError)> {
        let mut next = *self;
        let mut speeds = None;
        for (k, (name, value)) in values.into_iter().enumerate() {
            let i = check(name, value).map_err(|e| (k, e))?;
            next.values[i] = value;
            if i == V_MIN || i == V_MAX {
                speeds = Some((k, SPECS[i].name, value));
            }
        }
        if let Some((k, name, value)) = speeds {
            next.check_order(name, value).map_err(|e| (k, e))?;
        }
        *self = next;
        Ok(())
    }

    /// The file form: one `NAME = value` line per parameter, exact (shortest round-trip
    /// decimal of the f32).
    pub fn to_file(&self) -> String {
        let mut s = String::from("# cotiming COOP_* parameters, written by the daemon\n");
        for (spec, v) in SPECS.iter().zip(self.values) {
            let _ = writeln!(s, "{} = {:?}", spec.name, v);
        }
        s
    }

    /// Reads the file form over `self` (parameters absent from the file keep their value).
    /// Every value goes through the same checks as a PARAM_SET.
    pub fn apply_file(&mut self, text: &str, file: &str) -> Result<(), ParamError> {
        let err = |line: usize, msg: String| ParamError::File {
            file: file.to_string(),
            line,
            msg,
        };
        let mut values = Vec::new();
        let mut lines = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (name, value) = line
                .split_once('=')
                .ok_or_else(|| err(n + 1, "expected NAME = value".into()))?;
            let value: f32 = value
                .trim()
                .parse()
                .map_err(|_| err(n + 1, format!("{} is not a number", value.trim())))?;
            if let Some((_, why)) = RETIRED.iter().find(|(r, _)| *r == name.trim()) {
                tracing::warn!(
                    "{file}:{}: {} is retired and skipped: {why}",
                    n + 1,
                    name.trim()
                );
                continue;
            }
            values.push((name.trim(), value));
            lines.push(n + 1);
        }
        self.set_all(values)
            .map_err(|(k, e)| err(lines[k], e.to_string()))
    }
}

/// Checks `value` for parameter `name` on its own; its index.
fn check(name: &str, value: f32) -> Result<usize, ParamError> {
    if let Some((name, why)) = RETIRED.iter().find(|(r, _)| *r == name) {
        return Err(ParamError::Retired { name, why });
    }
    let i = CoopParams::index(name).ok_or_else(|| ParamError::Unknown(name.to_string()))?;
    let s = SPECS[i];
    let name = s.name;
    if !value.is_finite() {
        return Err(ParamError::NotFinite { name, value });
    }
    let v = value as f64;
    if v < s.min || v > s.max {
        return Err(ParamError::OutOfRange {
            name,
            value,
            min: s.min,
            max: s.max,
        });
    }
    if s.integer && value.fract() != 0.0 {
        return Err(ParamError::NotInteger { name, value });
    }
    Ok(i)
}

/// `--help` text listing every parameter.
pub fn help() -> String {
    let mut s = String::new();
    for p in SPECS {
        let _ = writeln!(s, "  {:<15} [{} .. {}] {}", p.name, p.min, p.max, p.help);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_mavlink_and_defaults_pass_their_own_checks() {
        let d = CoopParams::default();
        let mut again = CoopParams::default();
        for (s, v) in SPECS.iter().zip(d.values) {
            assert!(s.name.len() <= 16, "{}", s.name);
            again.set(s.name, v).unwrap();
        }
        assert_eq!(again, d);
    }

    #[test]
    fn bad_values_are_refused_and_change_nothing() {
        let mut p = CoopParams::default();
        let before = p;
        for (name, v) in [
            ("COOP_KAPPA", f32::NAN),
            ("COOP_KAPPA", f32::INFINITY),
            ("COOP_KAPPA", 1.5),
            ("COOP_K", 2.5),
            ("COOP_V_MIN", 29.0),
            ("COOP_NOPE", 1.0),
        ] {
            assert!(p.set(name, v).is_err(), "{name} = {v}");
            assert_eq!(p, before);
        }
        p.set("COOP_V_MAX", 30.0).unwrap();
        p.set("COOP_V_MIN", 29.0).unwrap();
    }

    #[test]
    fn the_file_round_trips_exactly_and_reports_its_line() {
        let mut p = CoopParams::default();
        p.set("COOP_C_FUEL", 1.234_567e-4).unwrap();
        let mut q = CoopParams::default();
        q.apply_file(&p.to_file(), "x").unwrap();
        assert_eq!(p, q);
        // A file from before COOP_TEAM was retired still loads; setting it is refused.
        q.apply_file(&format!("{}COOP_TEAM = 7\n", p.to_file()), "x")
            .unwrap();
        assert_eq!(p, q);
        let e = q.set("COOP_TEAM", 7.0).unwrap_err();
        assert!(e.to_string().contains("[team] members"), "{e}");
        let e = q
            .apply_file("# c\nCOOP_KAPPA = 0.2\nCOOP_K = nan\n", "f.params")
            .unwrap_err();
        assert!(e.to_string().starts_with("f.params:3:"), "{e}");
        assert_eq!(q, p, "a bad file changes nothing");
        // Values that are only consistent together load whatever their order (the file
        // writes V_MIN before V_MAX; raising both must still read back).
        let mut fast = CoopParams::default();
        fast.set("COOP_V_MAX", 35.0).unwrap();
        fast.set("COOP_V_MIN", 30.0).unwrap();
        let mut back = CoopParams::default();
        back.apply_file(&fast.to_file(), "x").unwrap();
        assert_eq!(back, fast);
        let e = back
            .apply_file("COOP_V_MIN = 40\nCOOP_V_MAX = 30\n", "f.params")
            .unwrap_err();
        assert!(e.to_string().starts_with("f.params:2:"), "{e}");
    }
}

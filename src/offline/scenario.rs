//! Scenario files (TOML): the threats, the team, its timing and the planner settings.
//!
//! Keys are exactly those documented in the README; an unknown key is an error, never ignored.
//! Every problem is reported as `file:line:column: message` at the offending value, so an
//! operator can fix a mission file without guessing.

use std::collections::BTreeMap;
use std::ops::Range;

use serde::Deserialize;
use toml::Spanned;

use cotiming_core::cf::CostWeights;
use cotiming_core::geom::{Rect, V2};
use cotiming_core::wpp::{
    DEFAULT_C_FUEL, DEFAULT_C_THREAT, DEFAULT_K_PATHS, DEFAULT_KAPPA, DEFAULT_MARGIN_M, Uav,
};

/// Largest coordinate accepted (m): 10,000 km from the origin.
const MAX_COORD: f64 = 1.0e7;

/// A problem in a scenario file, located.
pub type ScenarioError = cotiming_mav::located::Located;

/// The timing constraint's name (documentation; `delta_s` and `tau_s` decide).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimingKind {
    Simultaneous,
    Tight,
    Loose,
}

impl TimingKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            TimingKind::Simultaneous => "simultaneous",
            TimingKind::Tight => "tight",
            TimingKind::Loose => "loose",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    pub kind: TimingKind,
    /// Per UAV, in `[[uav]]` order: window opening after `Ts` (s).
    pub delta: Vec<f64>,
    /// Per UAV: window width (s).
    pub tau: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    pub k_paths: usize,
    pub weights: CostWeights,
    /// Speed at which edges are costed in the graph search (m/s); `None`: each UAV's mid speed.
    pub search_speed: Option<f64>,
    /// Clearance from the area's edges and the keep-outs for tracking error (m).
    pub margin: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            k_paths: DEFAULT_K_PATHS,
            weights: CostWeights {
                kappa: DEFAULT_KAPPA,
                c_threat: DEFAULT_C_THREAT,
                c_fuel: DEFAULT_C_FUEL,
            },
            search_speed: None,
            margin: DEFAULT_MARGIN_M,
        }
    }
}

/// One `[[uav]]` table: its system id and the vehicle as the planner sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavSpec {
    /// MAVLink system id.
    pub id: u8,
    pub vehicle: Uav,
}

/// Where each part of the file is, for errors found after parsing (infeasible timing, ...):
/// byte offsets into the file's text, turned into a line and column only for the part that is
/// wrong (working every value's out up front cost most of `cotiming plan` on a large field).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Locations {
    pub text: String,
    pub timing: usize,
    pub uav: Vec<usize>,
    pub threats: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub file: String,
    pub planner: PlannerConfig,
    pub timing: Timing,
    pub threats: Vec<V2>,
    pub area: Option<Rect>,
    pub uavs: Vec<UavSpec>,
    /// Things that are allowed but probably not meant (e.g. `kind` disagreeing with tau).
    pub warnings: Vec<String>,
    pub locations: Locations,
}

/// A number written as a TOML integer or float.
#[derive(Debug, Clone, Copy)]
struct Num(f64);

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}

type SNum = Spanned<Num>;
type SPoint = Spanned<[Num; 2]>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    planner: Option<Spanned<RawPlanner>>,
    timing: Spanned<RawTiming>,
    world: Spanned<RawWorld>,
    #[serde(default)]
    uav: Vec<Spanned<RawUav>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlanner {
    k_paths: Option<Spanned<i64>>,
    kappa: Option<SNum>,
    c_threat: Option<SNum>,
    c_fuel: Option<SNum>,
    search_speed_mps: Option<SNum>,
    margin_m: Option<SNum>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTiming {
    kind: Spanned<String>,
    delta_s: Spanned<Vec<SNum>>,
    tau_s: Spanned<Vec<SNum>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWorld {
    threats: Spanned<Vec<SPoint>>,
    area: Option<Spanned<[[Num; 2]; 2]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUav {
    id: Spanned<i64>,
    start: SPoint,
    heading_deg: SNum,
    target: SPoint,
    v_min: SNum,
    v_max: SNum,
    turn_rate_max_deg_s: SNum,
}

use cotiming_mav::located::line_col;

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, msg: impl Into<String>) -> ScenarioError {
        ScenarioError::at(self.text, self.file, span.start, msg)
    }
    fn pos(&self, span: Range<usize>) -> (usize, usize) {
        line_col(self.text, span.start)
    }
    fn finite(&self, v: &SNum, what: &str) -> Result<f64, ScenarioError> {
        let x = v.get_ref().0;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(v.span(), format!("{what} must be a finite number, not {x}")))
        }
    }
    fn point(&self, p: &SPoint, what: &str) -> Result<V2, ScenarioError> {
        let [n, e] = *p.get_ref();
        if !(n.0.is_finite() && e.0.is_finite()) {
            return Err(self.err(
                p.span(),
                format!("{what} must be finite [north, east] metres"),
            ));
        }
        if n.0.abs() > MAX_COORD || e.0.abs() > MAX_COORD {
            return Err(self.err(
                p.span(),
                format!("{what} is more than {MAX_COORD:e} m from the origin"),
            ));
        }
        Ok(V2::new(n.0, e.0))
    }
}

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(path: &std::path::Path) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError::unreadable(&file, "scenario", &e))?;
        Scenario::parse(&text, &file)
    }

    /// Parses and checks scenario text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let cx = Ctx { file, text };
        let raw: RawScenario =
            toml::from_str(text).map_err(|e| ScenarioError::toml(text, file, &e))?;
        let mut warnings = Vec::new();

        let mut planner = PlannerConfig::default();
        if let Some(p) = &raw.planner {
            let p = p.get_ref();
            if let Some(k) = &p.k_paths {
                let v = *k.get_ref();
                if !(1..=1000).contains(&v) {
                    return Err(cx.err(k.span(), format!("k_paths must be 1..=1000, not {v}")));
                }
                planner.k_paths = v as usize;
            }
            if let Some(k) = &p.kappa {
                let v = cx.finite(k, "kappa")?;
                if !(0.0..=1.0).contains(&v) {
                    return Err(cx.err(k.span(), format!("kappa must be in [0, 1], not {v}")));
                }
                planner.weights.kappa = v;
            }
            for (field, slot, name) in [
                (&p.c_threat, &mut planner.weights.c_threat, "c_threat"),
                (&p.c_fuel, &mut planner.weights.c_fuel, "c_fuel"),
            ] {
                if let Some(c) = field {
                    let v = cx.finite(c, name)?;
                    if v < 0.0 {
                        return Err(cx.err(c.span(), format!("{name} must not be negative")));
                    }
                    *slot = v;
                }
            }
            if let Some(s) = &p.search_speed_mps {
                let v = cx.finite(s, "search_speed_mps")?;
                if v <= 0.0 {
                    return Err(cx.err(s.span(), "search_speed_mps must be positive"));
                }
                planner.search_speed = Some(v);
            }
            if let Some(m) = &p.margin_m {
                let v = cx.finite(m, "margin_m")?;
                if !(0.0..=1000.0).contains(&v) {
                    return Err(cx.err(m.span(), format!("margin_m must be 0..=1000 m, not {v}")));
                }
                planner.margin = v;
            }
        }

        let mut threats = Vec::with_capacity(raw.world.get_ref().threats.get_ref().len());
        let mut threat_locs = Vec::new();
        for t in raw.world.get_ref().threats.get_ref() {
            threats.push(cx.point(t, "a threat")?);
            threat_locs.push(t.span().start);
        }
        let area = match &raw.world.get_ref().area {
            None => None,
            Some(a) => {
                let [[n0, e0], [n1, e1]] = *a.get_ref();
                let vals = [n0.0, e0.0, n1.0, e1.0];
                if vals.iter().any(|x| !x.is_finite() || x.abs() > MAX_COORD) {
                    return Err(cx.err(a.span(), "area corners must be finite metres"));
                }
                if !(n0.0 < n1.0 && e0.0 < e1.0) {
                    return Err(cx.err(
                        a.span(),
                        "area is [[n_min, e_min], [n_max, e_max]] with min < max",
                    ));
                }
                Some(Rect {
                    min: V2::new(n0.0, e0.0),
                    max: V2::new(n1.0, e1.0),
                })
            }
        };

        if raw.uav.is_empty() {
            return Err(cx.err(
                raw.world.span().end..raw.world.span().end,
                "the team is empty: add at least one [[uav]] table",
            ));
        }
        let mut uavs = Vec::with_capacity(raw.uav.len());
        let mut ids: BTreeMap<i64, Range<usize>> = BTreeMap::new();
        let mut uav_locs = Vec::new();
        for u in &raw.uav {
            uav_locs.push(u.span().start);
            let u = u.get_ref();
            let id = *u.id.get_ref();
            if !(1..=255).contains(&id) {
                return Err(cx.err(
                    u.id.span(),
                    format!("id is a MAVLink system id, 1..=255, not {id}"),
                ));
            }
            if let Some(first) = ids.insert(id, u.id.span()) {
                let (l, c) = cx.pos(first);
                return Err(cx.err(
                    u.id.span(),
                    format!("id {id} is already used by the UAV at line {l}, column {c}"),
                ));
            }
            let start = cx.point(&u.start, "start")?;
            let target = cx.point(&u.target, "target")?;
            if start == target {
                return Err(cx.err(u.target.span(), "target is the same point as start"));
            }
            let heading = cx.finite(&u.heading_deg, "heading_deg")?.to_radians();
            let v_min = cx.finite(&u.v_min, "v_min")?;
            let v_max = cx.finite(&u.v_max, "v_max")?;
            if v_min <= 0.0 {
                return Err(cx.err(u.v_min.span(), "v_min must be positive"));
            }
            if v_max < v_min {
                return Err(cx.err(
                    u.v_max.span(),
                    format!("v_max ({v_max}) is below v_min ({v_min})"),
                ));
            }
            if v_max > 1000.0 {
                return Err(cx.err(
                    u.v_max.span(),
                    "v_max above 1000 m/s is not an aircraft this plans for",
                ));
            }
            let rate = cx.finite(&u.turn_rate_max_deg_s, "turn_rate_max_deg_s")?;
            if !(rate > 0.0 && rate <= 360.0) {
                return Err(cx.err(
                    u.turn_rate_max_deg_s.span(),
                    "turn_rate_max_deg_s must be in (0, 360]",
                ));
            }
            for (p, span, what) in [
                (start, u.start.span(), "start"),
                (target, u.target.span(), "target"),
            ] {
                if let Some(i) = threats.iter().position(|&h| h == p) {
                    let (l, c) = line_col(text, threat_locs[i]);
                    return Err(cx.err(
                        span,
                        format!(
                            "the threat at line {l}, column {c} sits exactly on UAV {id}'s {what}: \
                             the exposure of every path would be infinite"
                        ),
                    ));
                }
                if let Some(a) = area {
                    if !a.contains(p) {
                        return Err(cx.err(span, format!("UAV {id}'s {what} is outside the area")));
                    }
                }
            }
            uavs.push(UavSpec {
                id: id as u8,
                vehicle: Uav {
                    start,
                    heading,
                    target,
                    v_min,
                    v_max,
                    turn_rate: rate.to_radians(),
                },
            });
        }

        let t = raw.timing.get_ref();
        let kind = match t.kind.get_ref().as_str() {
            "simultaneous" => TimingKind::Simultaneous,
            "tight" => TimingKind::Tight,
            "loose" => TimingKind::Loose,
            other => {
                return Err(cx.err(
                    t.kind.span(),
                    format!("kind must be \"simultaneous\", \"tight\" or \"loose\", not {other:?}"),
                ));
            }
        };
        let n = uavs.len();
        let list = |v: &Spanned<Vec<SNum>>, name: &str| -> Result<Vec<f64>, ScenarioError> {
            if v.get_ref().len() != n {
                return Err(cx.err(
                    v.span(),
                    format!(
                        "{name} has {} values for {n} UAVs (one per [[uav]], in order)",
                        v.get_ref().len()
                    ),
                ));
            }
            v.get_ref().iter().map(|x| cx.finite(x, name)).collect()
        };
        let delta = list(&t.delta_s, "delta_s")?;
        let tau = list(&t.tau_s, "tau_s")?;
        for (x, v) in tau.iter().zip(t.tau_s.get_ref()) {
            if *x < 0.0 {
                return Err(cx.err(v.span(), "tau_s values must not be negative"));
            }
        }
        let (kl, kc) = cx.pos(t.kind.span());
        let all_zero = |v: &[f64]| v.iter().all(|&x| x == 0.0);
        let mismatch = match kind {
            TimingKind::Simultaneous => !(all_zero(&delta) && all_zero(&tau)),
            TimingKind::Tight => !all_zero(&tau),
            TimingKind::Loose => all_zero(&tau),
        };
        if mismatch {
            warnings.push(format!(
                "{file}:{kl}:{kc}: kind = \"{}\" does not describe these delta_s/tau_s; they decide",
                kind.as_str()
            ));
        }
        if delta.first().is_some_and(|&d| d != 0.0) {
            let (l, c) = cx.pos(t.delta_s.span());
            warnings.push(format!(
                "{file}:{l}:{c}: delta_s of the first UAV is not 0, so Ts is not its window's opening"
            ));
        }

        Ok(Scenario {
            file: file.to_string(),
            planner,
            timing: Timing { kind, delta, tau },
            threats,
            area,
            uavs,
            warnings,
            locations: Locations {
                text: text.to_string(),
                timing: raw.timing.span().start,
                uav: uav_locs,
                threats: threat_locs,
            },
        })
    }

    /// `file:line:col` of the `i`-th UAV's table.
    pub fn uav_location(&self, i: usize) -> String {
        let at = self.locations.uav.get(i).copied().unwrap_or(0);
        let (l, c) = line_col(&self.locations.text, at);
        format!("{}:{l}:{c}", self.file)
    }

    /// `file:line:col` of the `[timing]` table.
    pub fn timing_location(&self) -> String {
        let (l, c) = line_col(&self.locations.text, self.locations.timing);
        format!("{}:{l}:{c}", self.file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[planner]
k_paths = 4
kappa = 0.25

[timing]
kind = "tight"
delta_s = [0, 40.0]
tau_s = [0, 0]

[world]
threats = [[1200.0, 850.0], [2400, 3100.0]]

[[uav]]
id = 1
start = [100.0, 200.0]
heading_deg = 45
target = [4600.0, 4500.0]
v_min = 18
v_max = 30.0
turn_rate_max_deg_s = 20.0

[[uav]]
id = 2
start = [300.0, 100.0]
heading_deg = 0.0
target = [4600.0, 4500.0]
v_min = 18.0
v_max = 30.0
turn_rate_max_deg_s = 20.0
"#;

    fn err(text: &str) -> ScenarioError {
        Scenario::parse(text, "s.toml").unwrap_err()
    }

    #[test]
    fn parses_the_documented_keys() {
        let s = Scenario::parse(GOOD, "s.toml").unwrap();
        assert_eq!(s.planner.k_paths, 4);
        assert_eq!(s.planner.weights.kappa, 0.25);
        assert_eq!(s.planner.weights.c_threat, DEFAULT_C_THREAT);
        assert_eq!(s.timing.delta, vec![0.0, 40.0]);
        assert_eq!(s.threats[1], V2::new(2400.0, 3100.0));
        assert_eq!(s.uavs[1].id, 2);
        assert!((s.uavs[0].vehicle.heading - 45f64.to_radians()).abs() < 1e-15);
        assert!((s.uavs[0].vehicle.turn_rate - 20f64.to_radians()).abs() < 1e-15);
        assert!(s.warnings.is_empty());
        assert_eq!(s.uav_location(1), "s.toml:23:1");
    }

    #[test]
    fn unknown_key_is_an_error_at_its_line() {
        let e = err(&GOOD.replace("kappa = 0.25", "kappa = 0.25\nkapa = 0.3"));
        assert_eq!((e.line, e.col), (5, 1), "{e}");
        assert!(e.msg.contains("kapa"), "{e}");
    }

    #[test]
    fn missing_key() {
        let e = err(&GOOD.replacen("v_min = 18\n", "", 1));
        // Reported at the table that lacks it.
        assert!(e.msg.contains("v_min"), "{e}");
        assert_eq!(e.line, 14, "{e}");
    }

    #[test]
    fn nan_and_ranges() {
        let e = err(&GOOD.replace(
            "v_max = 30.0\nturn_rate_max_deg_s = 20.0\n\n",
            "v_max = nan\nturn_rate_max_deg_s = 20.0\n\n",
        ));
        assert!(e.msg.contains("finite"), "{e}");
        assert_eq!((e.line, e.col), (20, 9), "{e}");
        let e = err(&GOOD.replacen("v_min = 18\n", "v_min = 31\n", 1));
        assert!(e.msg.contains("below v_min"), "{e}");
        let e = err(&GOOD.replace("kappa = 0.25", "kappa = 1.5"));
        assert_eq!((e.line, e.col), (4, 9));
        let e = err(&GOOD.replace("delta_s = [0, 40.0]", "delta_s = [0]"));
        assert!(e.msg.contains("1 values for 2 UAVs"), "{e}");
        let e = err(&GOOD.replace("tau_s = [0, 0]", "tau_s = [0, -1]"));
        assert!(e.msg.contains("negative"), "{e}");
        let e = err(&GOOD.replace("id = 2", "id = 1"));
        assert!(e.msg.contains("already used"), "{e}");
        let e = err(&GOOD.replace("id = 2", "id = 0"));
        assert!(e.msg.contains("1..=255"), "{e}");
    }

    #[test]
    fn empty_team() {
        let cut = GOOD.find("[[uav]]").unwrap();
        let e = err(&GOOD[..cut]
            .replace("[0, 40.0]", "[]")
            .replace("[0, 0]", "[]"));
        assert!(e.msg.contains("team is empty"), "{e}");
    }

    #[test]
    fn threat_on_a_start_or_target() {
        let e = err(&GOOD.replace("[2400, 3100.0]]", "[2400, 3100.0], [4600, 4500]]"));
        assert!(
            e.msg.contains("exposure of every path would be infinite"),
            "{e}"
        );
        assert!(e.msg.contains("target"), "{e}");
        assert_eq!(e.line, 18);
    }

    #[test]
    fn bad_syntax_and_types() {
        let e = err("[timing\nkind = 1");
        assert_eq!(e.line, 1);
        let e = err(&GOOD.replace("k_paths = 4", "k_paths = \"four\""));
        assert_eq!(e.line, 3, "{e}");
        let e = err(&GOOD.replace("kind = \"tight\"", "kind = \"exact\""));
        assert!(e.msg.contains("simultaneous"), "{e}");
    }

    #[test]
    fn kind_disagreeing_with_tau_is_a_warning() {
        let s = Scenario::parse(
            &GOOD.replace("kind = \"tight\"", "kind = \"loose\""),
            "s.toml",
        )
        .unwrap();
        assert_eq!(s.warnings.len(), 1);
        assert!(
            s.warnings[0].starts_with("s.toml:7:8:"),
            "{}",
            s.warnings[0]
        );
    }
}

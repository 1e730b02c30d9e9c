//! Parameters: the few a ground station reads and sets, named and typed as ArduPlane 4.7 names
//! and types them (integers as INT16 with their value in the float, as ArduPilot sends them;
//! clients such as MAVSDK refuse an integer read of a REAL32).

use super::*;

/// One parameter: its name, its MAVLink type and its value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Param {
    pub(super) name: &'static str,
    pub(super) kind: MavParamType,
    pub(super) value: f32,
}

/// Parameters a ground station may read and set.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Params {
    pub(super) values: Vec<Param>,
}

use MavParamType::{MAV_PARAM_TYPE_INT16 as INT16, MAV_PARAM_TYPE_REAL32 as REAL32};

/// Name, type and default, in PARAM_REQUEST_LIST order.
pub(super) const PARAMS: [(&str, MavParamType, f32); 8] = [
    ("SYSID_THISMAV", INT16, 1.0),
    ("AIRSPEED_MIN", INT16, 15.0),
    ("AIRSPEED_MAX", INT16, 35.0),
    ("AIRSPEED_CRUISE", REAL32, 25.0),
    ("ROLL_LIMIT_DEG", REAL32, 30.0),
    ("PTCH_LIM_MAX_DEG", REAL32, 30.0),
    ("WP_LOITER_RAD", INT16, 60.0),
    ("SIM_SPEEDUP", REAL32, 1.0),
];

impl Params {
    /// The defaults with the vehicle's own: its system id, the airframe's limits, the start
    /// airspeed as cruise and the simulator's speedup.
    pub(super) fn new(
        sysid: u8,
        limits: &crate::airframe::Limits,
        cruise: f64,
        speedup: f32,
    ) -> Params {
        let mut p = Params {
            values: PARAMS
                .iter()
                .map(|&(name, kind, value)| Param { name, kind, value })
                .collect(),
        };
        for (name, v) in [
            ("SYSID_THISMAV", sysid as f32),
            ("AIRSPEED_MIN", limits.airspeed_min as f32),
            ("AIRSPEED_MAX", limits.airspeed_max as f32),
            ("AIRSPEED_CRUISE", cruise as f32),
            ("ROLL_LIMIT_DEG", limits.roll_cmd_max_deg as f32),
            ("PTCH_LIM_MAX_DEG", limits.pitch_cmd_max_deg as f32),
            ("SIM_SPEEDUP", speedup),
        ] {
            if let Some(i) = p.index(name) {
                p.values[i].value = p.values[i].stored(v);
            }
        }
        p
    }

    pub(super) fn get(&self, name: &str) -> Option<f32> {
        self.values.iter().find(|p| p.name == name).map(|p| p.value)
    }

    pub(super) fn index(&self, name: &str) -> Option<usize> {
        self.values.iter().position(|p| p.name == name)
    }
}

impl Param {
    /// The value as the parameter stores it: an integer parameter keeps the integer part, a
    /// hundredth added first so that 70.99999 is 71 (as ArduPilot's `AP_Param::set_float`).
    pub(super) fn stored(&self, v: f32) -> f32 {
        match self.kind {
            MavParamType::MAV_PARAM_TYPE_REAL32 => v,
            _ => (v + 0.01f32.copysign(v)).trunc(),
        }
    }
}

impl Vehicle {
    pub(super) fn param_value(&self, index: usize) -> Option<MavMessage> {
        let p = *self.params.values.get(index)?;
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: p.value,
            param_count: self.params.values.len() as u16,
            param_index: index as u16,
            param_id: p.name.into(),
            param_type: p.kind,
        }))
    }

    pub(super) fn airspeed_limits(&self) -> (f64, f64) {
        let min = self.params.get("AIRSPEED_MIN").unwrap_or(15.0) as f64;
        let max = self.params.get("AIRSPEED_MAX").unwrap_or(35.0) as f64;
        (min, max)
    }

    /// PARAM_SET: a value outside the parameter's range (or not finite) is refused with a
    /// STATUSTEXT and the old value echoed, where ArduPilot would clamp it to the type's range;
    /// the simulator is stricter on purpose, so that a client's bad value shows in tests.
    pub(super) fn param_set(&mut self, from: Peer, p: &PARAM_SET_DATA) -> Msgs {
        let name = p
            .param_id
            .to_str()
            .unwrap_or("")
            .trim_end_matches('\0')
            .to_string();
        let Some(i) = self.params.index(&name) else {
            return vec![(
                Dest::To(from),
                text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Unknown parameter {name}"),
                ),
            )];
        };
        let v = self.params.values[i].stored(p.param_value);
        let (lo, hi) = self.airspeed_limits();
        let ok = v.is_finite()
            && match name.as_str() {
                "AIRSPEED_MIN" => v >= 5.0 && (v as f64) < hi,
                "AIRSPEED_MAX" => (v as f64) > lo && v <= 60.0,
                "AIRSPEED_CRUISE" => (v as f64) >= lo && (v as f64) <= hi,
                "ROLL_LIMIT_DEG" => (5.0..=80.0).contains(&v),
                "PTCH_LIM_MAX_DEG" => (1.0..=45.0).contains(&v),
                "WP_LOITER_RAD" => (1.0..=32_767.0).contains(&v),
                _ => false, // read-only
            };
        let mut out = vec![];
        if ok {
            self.params.values[i].value = v;
        } else {
            out.push((
                Dest::To(from),
                text(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Parameter {name} not set to {}", p.param_value),
                ),
            ));
        }
        if let Some(m) = self.param_value(i) {
            out.push((Dest::To(from), m));
        }
        out
    }
}

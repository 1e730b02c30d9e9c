//! The parameter protocol for the daemon's COOP_* table (component 191, through the autopilot's
//! routing): PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET answered with PARAM_VALUE; a
//! refused value is answered with the old one and a STATUSTEXT saying why.
//!
//! Pure: messages in; replies, texts, the file to save and the new table out.

use crate::daemon::COMPONENT;
use crate::daemon::params::{self, CoopParams};
use crate::dialect::cotiming::{MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA};

// Outputs live for an instant between handling and sending; boxing the message would only
// add an allocation per message.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum ParamOut {
    Send(MavMessage),
    Say(MavSeverity, String),
    /// The parameters file's new text.
    Save(String),
    /// The table changed: parameter `index` is new.
    Changed(CoopParams, usize),
}

pub fn param_value(p: &CoopParams, i: usize) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: p.values[i],
        param_count: params::SPECS.len() as u16,
        param_index: i as u16,
        param_id: params::SPECS[i].name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

fn name_of(id: &mavlink_core::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

#[derive(Debug, Clone)]
pub struct ParamServer {
    system_id: u8,
    params: CoopParams,
}

impl ParamServer {
    pub fn new(system_id: u8, params: CoopParams) -> ParamServer {
        ParamServer { system_id, params }
    }

    pub fn params(&self) -> &CoopParams {
        &self.params
    }

    /// Ours: addressed to component 191, or to component 0 with a COOP_ name.
    fn ours(&self, sys: u8, comp: u8, name: &str) -> bool {
        sys == self.system_id && (comp == COMPONENT || (comp == 0 && name.starts_with("COOP_")))
    }

    pub fn on_message(&mut self, msg: &MavMessage) -> Vec<ParamOut> {
        let mut out = Vec::new();
        match msg {
            MavMessage::PARAM_REQUEST_LIST(r)
                if r.target_system == self.system_id && r.target_component == COMPONENT =>
            {
                for i in 0..params::SPECS.len() {
                    out.push(ParamOut::Send(param_value(&self.params, i)));
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                let name = name_of(&r.param_id);
                if !self.ours(r.target_system, r.target_component, &name) {
                    return out;
                }
                let i = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|&i| i < params::SPECS.len())
                } else {
                    CoopParams::index(&name)
                };
                match i {
                    Some(i) => out.push(ParamOut::Send(param_value(&self.params, i))),
                    None if r.target_component == COMPONENT => out.push(ParamOut::Say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!("no parameter {name} (index {})", r.param_index),
                    )),
                    None => {}
                }
            }
            MavMessage::PARAM_SET(s) => {
                let name = name_of(&s.param_id);
                if !self.ours(s.target_system, s.target_component, &name) {
                    return out;
                }
                match self.params.set(&name, s.param_value) {
                    Ok(i) => {
                        tracing::info!("{name} = {}", s.param_value);
                        out.push(ParamOut::Send(param_value(&self.params, i)));
                        out.push(ParamOut::Save(self.params.to_file()));
                        out.push(ParamOut::Changed(self.params, i));
                    }
                    Err(e) => {
                        if let Some(i) = CoopParams::index(&name) {
                            out.push(ParamOut::Send(param_value(&self.params, i)));
                        }
                        out.push(ParamOut::Say(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            format!("refused: {e}"),
                        ));
                    }
                }
            }
            _ => {}
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::cotiming::{
        PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
    };

    fn set(comp: u8, name: &str, v: f32) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 2,
            target_component: comp,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    #[test]
    fn list_read_set_and_refusals() {
        let mut s = ParamServer::new(2, CoopParams::default());
        let list = s.on_message(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 2,
            target_component: COMPONENT,
        }));
        assert_eq!(list.len(), params::SPECS.len());
        // Another system's or the autopilot's list is not ours.
        assert!(
            s.on_message(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 2,
                target_component: 1,
            }))
            .is_empty()
        );
        let out = s.on_message(&set(COMPONENT, "COOP_DELTA", 40.0));
        assert!(
            matches!(&out[0], ParamOut::Send(MavMessage::PARAM_VALUE(v)) if v.param_value == 40.0)
        );
        assert!(matches!(&out[1], ParamOut::Save(t) if t.contains("COOP_DELTA = 40.0")));
        assert!(
            matches!(&out[2], ParamOut::Changed(p, i) if *i == params::DELTA && p.get(params::DELTA) == 40.0)
        );
        // Component 0 with a COOP_ name is ours too; a bad value is refused with the old one.
        let out = s.on_message(&set(0, "COOP_KAPPA", f32::NAN));
        assert!(
            matches!(&out[0], ParamOut::Send(MavMessage::PARAM_VALUE(v)) if v.param_value == 0.5)
        );
        assert!(matches!(&out[1], ParamOut::Say(_, t) if t.starts_with("refused")));
        assert_eq!(out.len(), 2);
        // Reading an unknown name says so.
        let out = s.on_message(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 2,
            target_component: COMPONENT,
            param_id: "COOP_NOPE".into(),
        }));
        assert!(matches!(&out[0], ParamOut::Say(_, t) if t.contains("no parameter COOP_NOPE")));
    }
}

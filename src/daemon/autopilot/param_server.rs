//! The parameter protocol for the daemon's COOP_* table (component 191, through the autopilot's
//! routing): PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET answered with PARAM_VALUE; a
//! refused value is answered with the old one and a STATUSTEXT saying why.
//!
//! A flood must not become a bigger flood: requests for the whole list merge until it goes out,
//! and it goes out at most every [`LIST_MIN_INTERVAL_S`] (a flood of 1,000 requests a second
//! got a full list each, 65,000 replies in 5 s); the parameters file is written at most every
//! [`SAVE_MIN_INTERVAL_S`], the last value set always (a later write, or [`ParamServer::flush`]
//! at shutdown).
//!
//! Pure: messages and wall time in; replies, texts, the file to save and the new table out.

use crate::daemon::COMPONENT;
use crate::daemon::params::{self, CoopParams};
use cotiming_core::time::WallTime;
use cotiming_mav::dialect::cotiming::{MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA};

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

/// The whole list goes out at most this often (wall s); requests meanwhile merge into one.
pub const LIST_MIN_INTERVAL_S: f64 = 0.25;
/// The parameters file is written at most this often (wall s).
pub const SAVE_MIN_INTERVAL_S: f64 = 1.0;

#[derive(Debug, Clone)]
pub struct ParamServer {
    system_id: u8,
    params: CoopParams,
    /// A list asked for and not yet sent; when the last one went.
    list_asked: bool,
    list_sent_at: WallTime,
    /// The file's text waiting to be written; when it last was.
    unsaved: Option<String>,
    saved_at: WallTime,
    /// List requests merged into one already pending, for the status and tests.
    pub lists_merged: u64,
}

impl ParamServer {
    pub fn new(system_id: u8, params: CoopParams) -> ParamServer {
        ParamServer {
            system_id,
            params,
            list_asked: false,
            list_sent_at: WallTime::NEG_INFINITY,
            unsaved: None,
            saved_at: WallTime::NEG_INFINITY,
            lists_merged: 0,
        }
    }

    pub fn params(&self) -> &CoopParams {
        &self.params
    }

    /// Ours: addressed to component 191, or to component 0 with a COOP_ name.
    fn ours(&self, sys: u8, comp: u8, name: &str) -> bool {
        sys == self.system_id && (comp == COMPONENT || (comp == 0 && name.starts_with("COOP_")))
    }

    /// Time passing: a merged list or a deferred save that is due now.
    pub fn tick(&mut self, now: WallTime) -> Vec<ParamOut> {
        let mut out = Vec::new();
        self.due(now, &mut out);
        out
    }

    /// The file's text not written yet, to write now (shutdown).
    pub fn flush(&mut self) -> Option<String> {
        self.unsaved.take()
    }

    fn due(&mut self, now: WallTime, out: &mut Vec<ParamOut>) {
        if self.list_asked && now - self.list_sent_at >= LIST_MIN_INTERVAL_S {
            self.list_asked = false;
            self.list_sent_at = now;
            for i in 0..params::SPECS.len() {
                out.push(ParamOut::Send(param_value(&self.params, i)));
            }
        }
        if self.unsaved.is_some() && now - self.saved_at >= SAVE_MIN_INTERVAL_S {
            self.saved_at = now;
            out.extend(self.flush().map(ParamOut::Save));
        }
    }

    pub fn on_message(&mut self, now: WallTime, msg: &MavMessage) -> Vec<ParamOut> {
        let mut out = Vec::new();
        match msg {
            MavMessage::PARAM_REQUEST_LIST(r)
                if r.target_system == self.system_id && r.target_component == COMPONENT =>
            {
                if self.list_asked {
                    self.lists_merged += 1;
                }
                self.list_asked = true;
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
                        self.unsaved = Some(self.params.to_file());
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
        self.due(now, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_mav::dialect::cotiming::{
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
        let list = s.on_message(
            WallTime(0.0),
            &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 2,
                target_component: COMPONENT,
            }),
        );
        assert_eq!(list.len(), params::SPECS.len());
        // Another system's or the autopilot's list is not ours.
        assert!(
            s.on_message(
                WallTime(0.0),
                &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                    target_system: 2,
                    target_component: 1,
                })
            )
            .is_empty()
        );
        let out = s.on_message(WallTime(0.0), &set(COMPONENT, "COOP_DELTA", 40.0));
        assert!(
            matches!(&out[0], ParamOut::Send(MavMessage::PARAM_VALUE(v)) if v.param_value == 40.0)
        );
        assert!(
            matches!(&out[1], ParamOut::Changed(p, i) if *i == params::DELTA && p.get(params::DELTA) == 40.0)
        );
        assert!(matches!(&out[2], ParamOut::Save(t) if t.contains("COOP_DELTA = 40.0")));
        // Component 0 with a COOP_ name is ours too; a bad value is refused with the old one.
        let out = s.on_message(WallTime(0.0), &set(0, "COOP_KAPPA", f32::NAN));
        assert!(
            matches!(&out[0], ParamOut::Send(MavMessage::PARAM_VALUE(v)) if v.param_value == 0.5)
        );
        assert!(matches!(&out[1], ParamOut::Say(_, t) if t.starts_with("refused")));
        assert_eq!(out.len(), 2);
        // Reading an unknown name says so.
        let out = s.on_message(
            WallTime(0.0),
            &MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: 2,
                target_component: COMPONENT,
                param_id: "COOP_NOPE".into(),
            }),
        );
        assert!(matches!(&out[0], ParamOut::Say(_, t) if t.contains("no parameter COOP_NOPE")));
    }

    fn sends(out: &[ParamOut]) -> usize {
        out.iter()
            .filter(|o| matches!(o, ParamOut::Send(_)))
            .count()
    }

    fn saves(out: &[ParamOut]) -> Vec<String> {
        out.iter()
            .filter_map(|o| match o {
                ParamOut::Save(t) => Some(t.clone()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_flood_of_list_requests_and_sets_is_merged_not_multiplied() {
        let n = params::SPECS.len();
        let mut s = ParamServer::new(2, CoopParams::default());
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 2,
            target_component: COMPONENT,
        });
        // 1,000 requests a second for 5 s, ticks every 50 ms as the shell ticks.
        let (mut replies, mut t) = (0, 0.0);
        for k in 0..5000 {
            t = k as f64 * 0.001;
            replies += sends(&s.on_message(WallTime(t), &list));
            if k % 50 == 0 {
                replies += sends(&s.tick(WallTime(t)));
            }
        }
        let lists = replies / n;
        assert_eq!(replies % n, 0, "whole lists only");
        let most = (5.0 / LIST_MIN_INTERVAL_S) as usize + 1;
        assert!(
            (most - 1..=most).contains(&lists),
            "{lists} lists for 5,000 requests"
        );
        // Every request was merged but the first of each list (and one left pending).
        assert!((5000 - lists - 1..=5000 - lists).contains(&(s.lists_merged as usize)));
        s.tick(WallTime(t + 0.5));
        // A request after a quiet spell is answered at once, and one asked for during the
        // interval goes when it ends.
        assert_eq!(sends(&s.on_message(WallTime(t + 1.0), &list)), n);
        assert_eq!(sends(&s.on_message(WallTime(t + 1.1), &list)), 0);
        assert_eq!(sends(&s.tick(WallTime(t + 1.2))), 0);
        assert_eq!(sends(&s.tick(WallTime(t + 1.25))), n);

        // Sets: every one answered and applied, the file written at most once a second, the
        // last value always (by a later tick, or flushed at shutdown).
        let mut written = Vec::new();
        for k in 0..1000 {
            let t = 10.0 + k as f64 * 0.001;
            let out = s.on_message(WallTime(t), &set(COMPONENT, "COOP_DELTA", k as f32));
            assert_eq!(sends(&out), 1);
            written.extend(saves(&out));
        }
        assert_eq!(written.len(), 1, "one write in the first second");
        let later = saves(&s.tick(WallTime(11.0)));
        assert!(later[0].contains("COOP_DELTA = 999.0"), "{later:?}");
        s.on_message(WallTime(11.5), &set(COMPONENT, "COOP_DELTA", 7.0));
        assert!(saves(&s.tick(WallTime(11.6))).is_empty(), "deferred");
        assert!(s.flush().is_some_and(|t| t.contains("COOP_DELTA = 7.0")));
        assert!(s.flush().is_none());
    }
}

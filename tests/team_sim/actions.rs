//! What a test does to the in-process team: lossy or cut autopilot links, missions, fences,
//! commands and parameters as a ground station sends them, signing, injected frames, killed
//! and restarted daemons and vehicles, a vehicle clock that steps.

use super::*;

impl Sim {
    /// Every autopilot link (daemon to vehicle and back) drops each frame with probability
    /// `loss`, on a schedule seeded by `seed`.
    pub fn set_autopilot_loss(&mut self, seed: u64, loss: f64) {
        self.ap_loss = loss;
        self.ap_rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    }

    /// Cuts vehicle `i`'s autopilot link off (`true`: every frame lost both ways) or puts it back.
    pub fn cut_autopilot_link(&mut self, i: usize, cut: bool) {
        self.ap_cut[i] = cut;
    }

    /// Whether vehicle `i`'s autopilot link loses this frame.
    pub(super) fn ap_lost(&mut self, i: usize) -> bool {
        if self.ap_cut[i] {
            self.ap_dropped += 1;
            return true;
        }
        if self.ap_loss > 0.0 && self.ap_rng.uniform() < self.ap_loss {
            self.ap_dropped += 1;
            return true;
        }
        false
    }

    fn geo(&self, p: V2) -> (f64, f64) {
        let g = self.frame.to_geodetic([p.x, p.y, 0.0]);
        (g.lat_deg, g.lon_deg)
    }

    /// Uploads the mission (home, then the target at 100 m) to every vehicle, as a GCS does.
    pub fn upload_mission(&mut self, target: V2) {
        self.target = target;
        let wp = MavCmd::MAV_CMD_NAV_WAYPOINT;
        let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
        let items = vec![
            item(
                0,
                wp,
                MavFrame::MAV_FRAME_GLOBAL,
                0.0,
                (ORIGIN[0], ORIGIN[1]),
                0.0,
            ),
            item(1, wp, rel, 0.0, self.geo(target), 100.0),
        ];
        for i in 0..self.vehicles.len() {
            self.upload(i, MavMissionType::MAV_MISSION_TYPE_MISSION, &items);
        }
    }

    /// The fence: the operating area as an inclusion polygon and each threat a keep-out circle.
    pub fn fence_items(&self, area: (V2, V2), threats: &[(V2, f64)]) -> Vec<MISSION_ITEM_INT_DATA> {
        let g = MavFrame::MAV_FRAME_GLOBAL;
        let (lo, hi) = area;
        let corners = [lo, V2::new(lo.x, hi.y), hi, V2::new(hi.x, lo.y)];
        let mut items = Vec::new();
        for c in corners {
            let seq = items.len() as u16;
            items.push(item(
                seq,
                MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                g,
                4.0,
                self.geo(c),
                0.0,
            ));
        }
        for &(c, r) in threats {
            let seq = items.len() as u16;
            items.push(item(
                seq,
                MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                g,
                r as f32,
                self.geo(c),
                0.0,
            ));
        }
        items
    }

    pub fn upload_fence(&mut self, i: usize, items: &[MISSION_ITEM_INT_DATA]) {
        self.upload(i, MavMissionType::MAV_MISSION_TYPE_FENCE, items);
    }

    /// The mission protocol from a GCS, through the vehicle's MAVLink handling.
    fn upload(&mut self, i: usize, kind: MavMissionType, items: &[MISSION_ITEM_INT_DATA]) {
        let sysid = self.vehicles[i].sysid;
        let mut next = Some(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: sysid,
            target_component: 1,
            mission_type: kind,
            opaque_id: 0,
        }));
        let mut guard = 0;
        while let Some(m) = next.take() {
            guard += 1;
            assert!(guard < 10_000, "upload did not finish");
            let frame = frame_of(255, 190, &m);
            let out = self.vehicles[i].handle(GCS, &frame, self.t);
            for (_, r) in out {
                let Reply::Msg(reply) = r else { continue };
                match reply {
                    MavMessage::MISSION_REQUEST_INT(rq) if rq.mission_type == kind => {
                        let mut it = items[rq.seq as usize].clone();
                        it.target_system = sysid;
                        it.target_component = 1;
                        it.mission_type = kind;
                        next = Some(MavMessage::MISSION_ITEM_INT(it));
                    }
                    MavMessage::MISSION_ACK(a) => {
                        assert_eq!(
                            a.mavtype,
                            MavMissionResult::MAV_MISSION_ACCEPTED,
                            "upload refused"
                        );
                    }
                    _ => {}
                }
            }
        }
    }

    /// COMMAND_LONG from the GCS to UAV `i`'s daemon (as the autopilot routes it).
    pub fn command(&mut self, i: usize, command: MavCmd) {
        let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command,
            target_system: i as u8 + 1,
            target_component: 191,
            ..Default::default()
        });
        let bytes = self.gcs_frame(&m);
        self.deliver_to_node(i, &bytes);
    }

    /// PARAM_SET from the GCS to UAV `i`'s daemon.
    pub fn set_param(&mut self, i: usize, name: &str, value: f32) {
        let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: i as u8 + 1,
            target_component: 191,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let bytes = self.gcs_frame(&m);
        self.deliver_to_node(i, &bytes);
    }

    /// A frame from the ground station (255, 190), signed when the autopilot links are.
    fn gcs_frame(&mut self, m: &MavMessage) -> Vec<u8> {
        let bytes = frame::encode(255, 190, 0, m);
        match &mut self.gcs_signing {
            Some(s) => s.sign(self.t, &bytes),
            None => bytes,
        }
    }

    /// Every autopilot link signed with `key`, as with the key set on each autopilot before
    /// take-off and `autopilot_signing_key` in each daemon's configuration (link id: 1). Call
    /// before the first step.
    pub fn sign_autopilot_links(&mut self, key: [u8; 32]) {
        self.ap_key = Some(key);
        self.gcs_signing = Some(cotiming_mav::signing::Signing::new(
            cotiming_mav::signing::Key::from_bytes(key),
            9,
            EPOCH_US as f64 * 1e-6,
        ));
        for i in 0..self.cfgs.len() {
            self.cfgs[i].autopilot_signing = Some(cotiming::daemon::config::LinkSigning {
                key: cotiming_mav::signing::Key::from_bytes(key),
                link_id: 1,
            });
            let cfg = &self.cfgs[i];
            let mut node = Node::new(cfg, cfg.params, None, 1000 + i as u32);
            node.set_unix_epoch(EPOCH_US as f64 * 1e-6);
            self.nodes[i] = Some(node);
            self.vehicles[i].set_signing_key(Some(cotiming_mav::signing::Key::from_bytes(key)));
        }
    }

    /// The daemons sign their autopilot links with `key`, but the autopilots have none (a
    /// key set in one place only).
    pub fn sign_daemons_only(&mut self, key: [u8; 32]) {
        self.sign_autopilot_links(key);
        self.ap_key = None;
        self.gcs_signing = None;
        for v in &mut self.vehicles {
            v.set_signing_key(None);
        }
    }

    fn deliver_to_node(&mut self, i: usize, bytes: &[u8]) {
        let t = self.t;
        if let Some(n) = &mut self.nodes[i] {
            let fx = n.on_autopilot(WallTime(t / self.speedup), Some(ap_addr(i)), bytes);
            self.effects(i, fx);
        }
    }

    /// The vehicles report no opaque ids for their stores, as ArduPilot does.
    pub fn without_ids(&mut self) {
        for v in &mut self.vehicles {
            v.missions.report_ids = false;
        }
    }

    /// A frame that claims to be from UAV `i`'s autopilot, sent to its daemon from `from`
    /// (another socket, or the autopilot's own address as a router would forward it).
    pub fn inject(&mut self, i: usize, from: Option<SocketAddr>, m: &MavMessage) {
        let bytes = frame::encode(i as u8 + 1, 1, 0, m);
        let t = self.t;
        let from = from.or(Some(ap_addr(i)));
        if let Some(n) = &mut self.nodes[i] {
            let fx = n.on_autopilot(WallTime(t / self.speedup), from, &bytes);
            self.effects(i, fx);
        }
    }

    /// Kills UAV `i`'s daemon (its autopilot flies on with the last setpoints).
    pub fn kill(&mut self, i: usize) {
        self.nodes[i] = None;
    }

    /// Restarts UAV `i`'s daemon from its files.
    pub fn restart(&mut self, i: usize) {
        let cfg = &self.cfgs[i];
        let mut p = cfg.params;
        if !self.params_files[i].is_empty() {
            let _ = p.apply_file(&self.params_files[i], "params");
        }
        let resume = cotiming::daemon::flight::resume::Resume::from_text(&self.state_files[i]);
        let mut node = Node::new(cfg, p, resume, 2000 + i as u32 + 10 * self.steps as u32);
        node.set_unix_epoch(EPOCH_US as f64 * 1e-6);
        self.nodes[i] = Some(node);
    }

    /// Vehicle `i`'s autopilot restarts (a SITL process started again): a new vehicle at its
    /// start, boot time from 0, the unix clock going on, and its mission and fence lists empty.
    pub fn restart_vehicle(&mut self, i: usize) {
        let (start, wind) = self.made[i].clone();
        let origin = self.frame.origin();
        let epoch = EPOCH_US + (self.t * 1e6).round() as u64;
        self.epochs[i] = epoch;
        self.vehicles[i] = vehicle(i, origin, start, wind, epoch);
        self.vehicles[i].set_signing_key(self.ap_key.map(cotiming_mav::signing::Key::from_bytes));
    }

    /// Vehicle `i`'s unix clock steps to `EPOCH_US + offset` (s) at boot: from now on it
    /// is `offset` s from the true time (arrivals are judged on the vehicle's clock).
    pub fn set_vehicle_clock(&mut self, i: usize, offset: f64) {
        let epoch = (EPOCH_US as i64 + (offset * 1e6).round() as i64) as u64;
        self.epochs[i] = epoch;
        self.vehicles[i].set_epoch_us(epoch);
        // The closest approach is bracketed on the new clock from here.
        self.seen[i].prev = None;
    }

    /// Every daemon signs its team frames with `key` (link id: its index) and refuses
    /// what is not signed with it. Call before the first step.
    pub fn sign_team(&mut self, key: [u8; 32]) {
        for i in 0..self.cfgs.len() {
            if let Some(t) = &mut self.cfgs[i].team {
                t.signing = Some(cotiming::daemon::config::LinkSigning {
                    key: cotiming_mav::signing::Key::from_bytes(key),
                    link_id: i as u8,
                });
            }
            let cfg = &self.cfgs[i];
            let mut node = Node::new(cfg, cfg.params, None, 1000 + i as u32);
            node.set_unix_epoch(EPOCH_US as f64 * 1e-6);
            self.nodes[i] = Some(node);
        }
    }
}

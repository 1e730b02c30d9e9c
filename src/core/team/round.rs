//! A round: entering it with a view, publishing this member's function (checked as strictly
//! as a teammate's), voting once every function of the view is in, committing once the votes
//! cover the view, and following agreements a teammate flies that this member missed.

use super::*;
use cotiming_mav::dialect::cotiming::CoopFunctionFlags;

impl Team {
    pub(super) fn enter(&mut self, now: WallTime, round: u32, out: &mut Vec<Event>) {
        self.start_by = None;
        self.resume_by = None;
        self.view = self.compute_view(now);
        // A decided round not committed yet stays, so a teammate's commit of it still counts.
        let old = std::mem::take(&mut self.r);
        if old.entered && old.own.is_some() && !old.done {
            self.prev = Some(old.clone());
        } else if old.done {
            self.prev = None;
        }
        // Members awaited in the round before without anything from them stay awaited since
        // then: a ghost is left out over rounds, not waited for afresh in each.
        let delivered = |id: u8| {
            old.functions
                .get(&id)
                .is_some_and(|f| f.view.contains(self.me))
        };
        let view = self.view;
        self.waiting.retain(|id, _| view.contains(*id));
        for id in view.iter().filter(|&i| i != self.me) {
            if delivered(id) || !old.entered || !self.waiting.contains_key(&id) {
                self.waiting.insert(id, now);
            }
        }
        self.round = round;
        self.r = RoundState {
            mission: self.mission,
            round,
            entered: true,
            view,
            started: now,
            ..RoundState::default()
        };
        let (m, r) = (self.mission, round);
        out.push(Event::Round {
            mission: m,
            round: r,
            view,
        });
        if !view.contains(self.me) {
            return;
        }
        if self.ready && self.joined {
            out.push(Event::NeedFunction {
                mission: m,
                round: r,
            });
        } else {
            self.abstain(now, out);
        }
    }

    /// Publishes that this member takes no part in the round.
    fn abstain(&mut self, now: WallTime, out: &mut Vec<Event>) {
        let offer = Offer {
            t0_us: 0,
            ts_min_us: 0,
            delta: 0.0,
            tau: 0.0,
            flags: CoopFunctionFlags::COOP_FUNCTION_ABSTAIN.bits(),
            pieces: Vec::new(),
        };
        self.put_own(now, &offer, out);
    }

    /// This member's function for `round` (ignored when the round is no longer current). A
    /// function a teammate would refuse is not published: the member abstains and says why.
    pub fn publish(
        &mut self,
        now: WallTime,
        mission: u32,
        round: u32,
        offer: &Offer,
        out: &mut Vec<Event>,
    ) {
        if (mission, round) != (self.mission, self.round) || !self.r.entered || self.r.published {
            return;
        }
        let f = self.own_function(offer);
        if let Err(e) = f.plausible(self.vehicle_now(now).map(VehicleTime::secs)) {
            out.push(Event::Note(format!(
                "team round {round}: this UAV's own coordination function fails the checks a \
                 teammate's must pass ({e}): not published; this UAV abstains and the team \
                 decides without it"
            )));
            self.abstain(now, out);
            return;
        }
        self.put_own(now, offer, out);
    }

    fn own_function(&self, offer: &Offer) -> Function {
        Function::new(
            self.me,
            self.incarnation,
            self.mission,
            self.round,
            self.r.view,
            offer.t0_us,
            offer.ts_min_us,
            offer.delta,
            offer.tau,
            offer.flags,
            &offer.pieces,
        )
    }

    fn put_own(&mut self, now: WallTime, offer: &Offer, out: &mut Vec<Event>) {
        let f = self.own_function(offer);
        self.r.published = true;
        if !self.solo() {
            for c in f.chunks() {
                out.push(Event::Send(Dest::All, MavMessage::COOP_FUNCTION(c)));
            }
            self.r.sent.insert(self.me, now);
        }
        self.r.functions.insert(self.me, f);
        self.try_decide(now, out);
    }

    /// A complete function of the current round from a teammate (checked).
    pub(super) fn take_function(&mut self, now: WallTime, f: Function, out: &mut Vec<Event>) {
        let id = f.sender;
        // Readmission changes the view, which starts a new round: decided first, done last,
        // so this round's function goes into this round.
        let readmit = f.view.contains(self.me)
            && match self.left_out.get(&id) {
                Some(false) => true,
                Some(true) => f.view == self.view.union(&Members::one(id)),
                None => false,
            };
        if f.view.contains(self.me) {
            self.waiting.remove(&id);
        }
        // Members of the view this member does not hear cannot say what they lack: a new
        // function is forwarded once at once, for them (a one-way ring, a relay).
        let unseen = self
            .r
            .view
            .minus(&self.direct(now))
            .minus(&Members::one(self.me))
            .minus(&Members::one(id));
        if !unseen.is_empty() && !self.solo() {
            for c in f.chunks() {
                out.push(Event::Send(Dest::All, MavMessage::COOP_FUNCTION(c)));
            }
            self.r.sent.insert(id, now);
        }
        debug_assert_eq!((f.mission, f.round), (self.mission, self.round));
        self.r.functions.insert(id, f);
        self.try_decide(now, out);
        if readmit {
            self.readmit(now, id, out);
        }
    }

    pub(super) fn try_decide(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.r.own.is_some() || !self.r.published {
            return;
        }
        let view = self.r.view;
        let mut fs: Vec<&Function> = Vec::new();
        for id in view.iter() {
            match self.r.functions.get(&id) {
                Some(f) if f.view == view => fs.push(f),
                _ => return,
            }
        }
        let outcome = wire::decide(&fs);
        let digest = wire::digest(self.mission, self.round, &view, &fs);
        self.r.own = Some((Vote::of(digest, &outcome), outcome));
        self.r.voted = Members::one(self.me);
        self.beat_soon = true;
        // Votes already heard.
        let heard: Vec<(u32, u32, Option<Vote>, Members)> = self
            .peers
            .values()
            .map(|p| (p.mission, p.round, p.vote, p.voted))
            .collect();
        for (m, r, v, voted) in heard {
            if (m, r) == (self.mission, self.round) && v == self.r.own.as_ref().map(|o| o.0) {
                self.r.voted = self.r.voted.union(&voted);
            }
        }
        self.try_commit(now, out);
    }

    /// A teammate's vote on `(mission, round)` with the members known to have voted it.
    pub(super) fn on_vote(
        &mut self,
        now: WallTime,
        from: u8,
        (mission, round): (u32, u32),
        vote: Vote,
        voted: Members,
        out: &mut Vec<Event>,
    ) {
        if let Some(p) = &mut self.prev
            && (p.mission, p.round) == (mission, round)
            && p.own.as_ref().map(|o| o.0) == Some(vote)
        {
            p.voted = p.voted.union(&voted);
            if p.voted.is_superset(&p.view) {
                self.commit_prev(out);
            }
            return;
        }
        if (mission, round) != (self.mission, self.round) || self.r.done {
            return;
        }
        let Some((own, _)) = &self.r.own else { return };
        if *own == vote {
            let grown = self.r.voted.union(&voted);
            self.beat_soon |= grown != self.r.voted;
            self.r.voted = grown;
            self.try_commit(now, out);
        } else if voted.contains(from) && self.r.view.contains(from) {
            out.push(Event::Note(format!(
                "team round {}: UAV {from} decided on other functions or another Ts; starting round {}",
                self.round,
                next(self.round)
            )));
            self.new_round(now, out);
        }
    }

    fn try_commit(&mut self, _now: WallTime, out: &mut Vec<Event>) {
        if self.r.done || self.r.own.is_none() || !self.r.voted.is_superset(&self.r.view) {
            return;
        }
        self.r.done = true;
        self.r.voted = self.r.voted.union(&self.r.view);
        self.prev = None;
        let r = self.r.clone();
        self.settle(&r, out);
    }

    /// A teammate committed the round before, which this member decided the same way.
    fn commit_prev(&mut self, out: &mut Vec<Event>) {
        let Some(p) = self.prev.take() else { return };
        if self
            .agreed
            .as_ref()
            .is_some_and(|a| !after(p.round, a.round))
        {
            return;
        }
        self.settle(&p, out);
    }

    fn settle(&mut self, r: &RoundState, out: &mut Vec<Event>) {
        let Some((vote, outcome)) = &r.own else {
            return;
        };
        match outcome {
            Ok(d) => {
                let functions: Vec<Function> = r
                    .view
                    .iter()
                    .filter_map(|i| r.functions.get(&i).cloned())
                    .collect();
                let a = Agreement {
                    mission: r.mission,
                    round: r.round,
                    members: r.view,
                    digest: vote.digest,
                    decision: d.clone(),
                    functions,
                };
                self.agreed = Some(a.clone());
                if self
                    .wanted
                    .as_ref()
                    .is_some_and(|w| !after(w.round, r.round))
                {
                    self.wanted = None;
                }
                out.push(Event::Agreed(a));
            }
            Err(e) => out.push(Event::Failed {
                mission: r.mission,
                round: r.round,
                members: r.view,
                error: e.clone(),
            }),
        }
    }

    /// A teammate flies the agreement `(mission, round, digest)`, later than this member's:
    /// committed there means every member of it voted it. This member commits it when it
    /// voted the same; otherwise it asks for its functions.
    pub(super) fn teammate_agreed(
        &mut self,
        now: WallTime,
        from: u8,
        (mission, round, digest): (u32, u32, [u8; 16]),
        out: &mut Vec<Event>,
    ) {
        if mission != self.mission || round == 0 {
            return;
        }
        if let Some(a) = &self.agreed
            && !after(round, a.round)
        {
            return;
        }
        if !after(self.round, round) && round != self.round {
            // A round this member has not even reached: it follows it as a round.
            return;
        }
        let own_digest = |r: &RoundState| r.own.as_ref().map(|o| o.0.digest);
        if (self.r.round, own_digest(&self.r)) == (round, Some(digest)) && !self.r.done {
            self.r.voted = self.r.voted.union(&self.r.view);
            self.try_commit(now, out);
            return;
        }
        if let Some(p) = &self.prev
            && (p.round, own_digest(p)) == (round, Some(digest))
        {
            self.commit_prev(out);
            return;
        }
        if self
            .wanted
            .as_ref()
            .is_some_and(|w| w.round == round && w.digest == digest)
        {
            return;
        }
        if now - self.other_said > STUCK_S {
            self.other_said = now;
            out.push(Event::Note(format!(
                "team: UAV {from} flies the agreement of round {round}, which this UAV missed: \
                 asking for its functions"
            )));
        }
        self.wanted = Some(Wanted {
            mission,
            round,
            digest,
            asked: WallTime::NEG_INFINITY,
            assemblies: BTreeMap::new(),
            functions: BTreeMap::new(),
        });
        self.want_missed(now, out);
    }

    /// Asks for the functions of the agreement missed, every [`RESEND_S`].
    pub(super) fn want_missed(&mut self, now: WallTime, out: &mut Vec<Event>) {
        let Some(w) = &mut self.wanted else { return };
        if now - w.asked < RESEND_S {
            return;
        }
        w.asked = now;
        out.push(Event::Send(
            Dest::All,
            MavMessage::COOP_WANT(cotiming_mav::dialect::cotiming::COOP_WANT_DATA {
                team_mission: w.mission,
                round: w.round,
                digest: w.digest,
            }),
        ));
    }

    /// A function of the agreement missed: once all are in and their digest is the one
    /// flown, the agreement is this member's too.
    pub(super) fn take_wanted(&mut self, f: Function, out: &mut Vec<Event>) {
        let Some(w) = &mut self.wanted else { return };
        let view = f.view;
        w.functions.insert(f.sender, f);
        if !view
            .iter()
            .all(|i| w.functions.get(&i).is_some_and(|g| g.view == view))
        {
            return;
        }
        let fs: Vec<&Function> = view.iter().filter_map(|i| w.functions.get(&i)).collect();
        if wire::digest(w.mission, w.round, &view, &fs) != w.digest {
            return;
        }
        let outcome = wire::decide(&fs);
        let r = RoundState {
            mission: w.mission,
            round: w.round,
            entered: true,
            view,
            own: Some((Vote::of(w.digest, &outcome), outcome)),
            functions: fs.iter().map(|f| (f.sender, (*f).clone())).collect(),
            ..RoundState::default()
        };
        self.wanted = None;
        if self.prev.as_ref().is_some_and(|p| !after(p.round, r.round)) {
            self.prev = None;
        }
        if (r.mission, r.round) == (self.mission, self.round) {
            self.r.done = true;
        }
        self.settle(&r, out);
    }

    /// A teammate asks for the functions of an agreement: sent again if it is this member's.
    pub(super) fn on_want(
        &mut self,
        now: WallTime,
        mission: u32,
        round: u32,
        digest: [u8; 16],
        out: &mut Vec<Event>,
    ) {
        let Some(a) = &self.agreed else { return };
        if (a.mission, a.round, a.digest) != (mission, round, digest) {
            return;
        }
        let at = self
            .resent
            .entry((mission, round))
            .or_insert(WallTime::NEG_INFINITY);
        if now - *at < RESEND_S {
            return;
        }
        *at = now;
        for f in &a.functions {
            for c in f.chunks() {
                out.push(Event::Send(Dest::All, MavMessage::COOP_FUNCTION(c)));
            }
        }
        while self.resent.len() > 8 {
            self.resent.pop_first();
        }
    }

    /// Moves to `(mission, round)` when it is ahead of this member and `sender` is in good
    /// standing, at most [`MAX_STEP`] ahead. `false`: not the current round (stale, or not
    /// followed).
    pub(super) fn catch_up(
        &mut self,
        now: WallTime,
        sender: u8,
        mission: u32,
        round: u32,
        out: &mut Vec<Event>,
    ) -> bool {
        if mission != self.mission && !self.follow_mission(now, sender, mission, out) {
            return false;
        }
        if (mission, round) == (self.mission, self.round) && self.r.entered {
            return true;
        }
        if round == self.round && !self.r.entered {
            self.enter(now, round, out);
            return true;
        }
        if !after(round, self.round) || ahead(round, self.round) > MAX_STEP {
            return false;
        }
        if !self.standing(now, sender) {
            return false;
        }
        self.enter(now, round, out);
        true
    }

    /// Joins the mission `mission` a teammate in good standing is in.
    pub(super) fn follow_mission(
        &mut self,
        now: WallTime,
        by: u8,
        mission: u32,
        out: &mut Vec<Event>,
    ) -> bool {
        if mission == 0 || !self.standing(now, by) {
            return false;
        }
        let reference = if self.mission != 0 {
            self.mission
        } else {
            self.highest_mission
        };
        if reference != 0 && (!after(mission, reference) || ahead(mission, reference) > MAX_STEP) {
            return false;
        }
        if self.mission != 0 && !self.arrived {
            // In a mission of its own: a later one started elsewhere replaces it.
            out.push(Event::Note(format!(
                "team: UAV {by} is in team mission {mission}, after this UAV's {}: joining it",
                self.mission
            )));
        }
        self.set_mission(mission);
        self.joined = self.ready;
        if self.ready {
            out.push(Event::Joined { mission, by });
        }
        true
    }

    /// Not ready when its mission was joined, now ready: it takes part from the next round.
    pub(super) fn join_when_ready(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.mission == 0 || self.joined || !self.ready {
            return;
        }
        self.joined = true;
        out.push(Event::Joined {
            mission: self.mission,
            by: self.me,
        });
        self.new_round(now, out);
    }
}

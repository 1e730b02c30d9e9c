//! Who is counted: members alive by any path (heartbeat counts relayed in COOP_REACH), less
//! those left out (no function counting this member) and those whose system id two daemons
//! share. Every member applies the same rules to the same gossip, so views converge.

use super::*;

/// Heartbeat counts run 1..=255 and wrap to 1 (0 is "never heard").
pub(super) fn next_beat(b: u8) -> u8 {
    if b == 255 { 1 } else { b + 1 }
}

/// How far count `a` is ahead of `b` (negative: behind), in serial order on the 255-cycle.
pub(super) fn beat_ahead(a: u8, b: u8) -> i32 {
    let d = (a as i32 - b as i32).rem_euclid(255);
    if d < 128 { d } else { d - 255 }
}

/// A relayed count is believed at most this many beats ahead of the one known (10 s of
/// heartbeats): one forged COOP_REACH cannot hold a ghost up, or push a real member's count
/// beyond its own, for long.
pub const MAX_BEAT_STEP: i32 = 40;

impl Team {
    /// Alive: its heartbeat count moved within [`SILENCE_S`], or heard first hand.
    pub(super) fn alive(&self, now: WallTime, id: u8) -> bool {
        self.beats
            .get(&id)
            .is_some_and(|b| now - b.moved < SILENCE_S)
            || self
                .peers
                .get(&id)
                .is_some_and(|p| now - p.last < SILENCE_S)
    }

    pub(super) fn duplicated(&self, now: WallTime, id: u8) -> bool {
        self.dup_seen.get(&id).is_some_and(|&t| now < t)
            || self.dup_reported.get(&id).is_some_and(|&t| now < t)
    }

    /// In good standing: a member counted now (whose rounds and missions are followed).
    pub(super) fn standing(&self, now: WallTime, id: u8) -> bool {
        id != self.me
            && self.roster.contains(id)
            && self.alive(now, id)
            && !self.duplicated(now, id)
            && !self.left_out.contains_key(&id)
    }

    pub(super) fn compute_view(&self, now: WallTime) -> Members {
        let mut v = Members::one(self.me);
        for id in self.roster.iter() {
            if self.standing(now, id) {
                v.insert(id);
            }
        }
        v
    }

    /// A heartbeat count for `id`: first hand it is the member's own; second hand it is
    /// believed only when ahead by at most [`MAX_BEAT_STEP`].
    pub(super) fn on_count(&mut self, now: WallTime, id: u8, count: u8, first_hand: bool) {
        if count == 0 || id == self.me || !self.roster.contains(id) {
            return;
        }
        match self.beats.get_mut(&id) {
            Some(b) => {
                let d = beat_ahead(count, b.count);
                if first_hand {
                    if d != 0 {
                        b.moved = now;
                    }
                    b.count = count;
                } else if d > 0 && d <= MAX_BEAT_STEP {
                    b.count = count;
                    b.moved = now;
                }
            }
            // First heard of (itself or from others): alive from now.
            None => {
                self.beats.insert(id, Beat { count, moved: now });
            }
        }
    }

    /// A first-hand COOP_PEER's incarnation: the one before again soon after a change is two
    /// daemons with one system id.
    pub(super) fn on_incarnation(&mut self, now: WallTime, id: u8, inc: u32, out: &mut Vec<Event>) {
        let Some(p) = self.peers.get_mut(&id) else {
            return;
        };
        if p.incarnation == inc {
            return;
        }
        let old = p.incarnation;
        let alternating = p
            .before
            .is_some_and(|(b, t)| b == inc && now - t < SILENCE_S);
        p.before = Some((old, now));
        p.incarnation = inc;
        if old != 0 && alternating {
            self.dup_seen.insert(id, now + SILENCE_S);
            self.say_duplicate(id, out);
        }
    }

    /// Another daemon sends with this member's own system id.
    pub(super) fn own_id_elsewhere(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if !self.dup_seen.get(&self.me).is_some_and(|&t| now < t) {
            out.push(Event::Note(format!(
                "another daemon on the team link uses this UAV's system id {}: the team leaves \
                 both out while it does (give every UAV its own SYSID_THISMAV)",
                self.me
            )));
        }
        self.dup_seen.insert(self.me, now + SILENCE_S);
    }

    pub(super) fn say_duplicate(&mut self, id: u8, out: &mut Vec<Event>) {
        if id != self.me && self.dup_said.insert(id) {
            out.push(Event::Note(format!(
                "team: two daemons use system id {id}: left out while they do"
            )));
        }
    }

    /// First-hand duplicate findings as a heartbeat carries them.
    pub(super) fn first_hand_duplicates(&self, now: WallTime) -> Members {
        self.dup_seen
            .iter()
            .filter(|(_, t)| now < **t)
            .map(|(&id, _)| id)
            .collect()
    }

    fn leave_out(&mut self, id: u8, differs: bool, out: &mut Vec<Event>) {
        if self.left_out.insert(id, differs).is_none() {
            out.push(Event::Note(if differs {
                format!(
                    "team: UAV {id} counts other members than this UAV for {:.1} s: left out \
                     until its view matches",
                    2.0 * FUNCTION_WAIT_S
                )
            } else {
                format!(
                    "team: no function from UAV {id} in {FUNCTION_WAIT_S:.1} s that counts this \
                     UAV: left out until one comes"
                )
            }));
        }
    }

    pub(super) fn readmit(&mut self, now: WallTime, id: u8, out: &mut Vec<Event>) {
        if self.left_out.remove(&id).is_some() {
            out.push(Event::Note(format!(
                "team: UAV {id} counts this UAV again: back in"
            )));
            self.check_view(now, out);
        }
    }

    /// Members of the round awaited too long are left out.
    fn check_waiting(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if !self.r.entered || self.r.done || self.mission == 0 {
            return;
        }
        let me = self.me;
        let late: Vec<(u8, bool)> = self
            .waiting
            .iter()
            .filter_map(|(&id, &since)| {
                let f = self.r.functions.get(&id);
                let (limit, differs) = match f {
                    Some(f) if f.view.contains(me) && f.view == self.r.view => return None,
                    Some(f) if f.view.contains(me) => (2.0 * FUNCTION_WAIT_S, true),
                    _ => (FUNCTION_WAIT_S, false),
                };
                (now - since > limit).then_some((id, differs))
            })
            .collect();
        for (id, differs) in late {
            self.waiting.remove(&id);
            self.leave_out(id, differs, out);
        }
    }

    /// Membership from liveness, duplicates and functions: a change in a mission starts a
    /// new round.
    pub(super) fn check_view(&mut self, now: WallTime, out: &mut Vec<Event>) {
        self.dup_seen.retain(|_, t| now < *t);
        self.dup_reported.retain(|_, t| now < *t);
        let dups: Vec<u8> = self.dup_said.iter().copied().collect();
        for id in dups {
            if !self.duplicated(now, id) {
                self.dup_said.remove(&id);
            }
        }
        // A member left out that is gone altogether is forgotten: back, it is awaited afresh.
        let gone: Vec<u8> = self
            .left_out
            .keys()
            .copied()
            .filter(|&id| !self.alive(now, id))
            .collect();
        for id in gone {
            self.left_out.remove(&id);
        }
        self.check_waiting(now, out);
        let v = self.compute_view(now);
        if v == self.view {
            return;
        }
        for id in self.view.minus(&v).iter().filter(|&i| i != self.me) {
            out.push(Event::Lost(id));
        }
        for id in v.minus(&self.view).iter().filter(|&i| i != self.me) {
            out.push(Event::Back(id));
        }
        self.view = v;
        if self.start_by.is_some() || self.resume_by.is_some() {
            self.begin_when_ready(now, out);
        } else if self.mission != 0 && self.r.entered {
            self.new_round(now, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beat_counts_wrap() {
        assert_eq!(next_beat(255), 1);
        assert_eq!(beat_ahead(1, 255), 1);
        assert_eq!(beat_ahead(255, 1), -1);
        assert_eq!(beat_ahead(10, 5), 5);
        assert_eq!(beat_ahead(5, 10), -5);
        assert_eq!(beat_ahead(7, 7), 0);
    }
}

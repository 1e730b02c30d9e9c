//! One simulated aircraft: the model, its wind and its autopilot, stepped at 100 Hz with the
//! loads held over each step. Pure: the caller owns time.

use crate::airframe::Airframe;
use crate::autopilot::{self, Autopilot, Commands, Design, Measurement};
use crate::model::{self, Controls, Loads, State, V3};
use crate::trim::{self, TrimError};
use crate::wind::Wind;

/// The simulation step (s).
pub const DT: f64 = 0.01;

#[derive(Debug, Clone)]
pub struct Aircraft {
    pub airframe: Airframe,
    pub state: State,
    pub autopilot: Autopilot,
    pub wind: Wind,
    pub commands: Commands,
    pub controls: Controls,
    pub loads: Loads,
    /// Simulated time (s).
    pub t: f64,
    gust: V3,
}

impl Aircraft {
    /// An aircraft in level flight at `airspeed`, its autopilot designed at that trim and
    /// holding the current course, altitude and airspeed.
    pub fn new(
        airframe: Airframe,
        state: State,
        wind: Wind,
        design: &Design,
    ) -> Result<Aircraft, TrimError> {
        let va = state.vel.norm();
        let t = trim::trim(&airframe, va, 0.0, f64::INFINITY)?;
        let tf = trim::transfer_functions(&airframe, &t);
        let gains = autopilot::design(&airframe, &t, &tf, design);
        let m = Measurement::of(&state, va);
        let commands = Commands {
            course: m.course,
            course_rate: 0.0,
            altitude: m.altitude,
            airspeed: va,
        };
        // Start trimmed: body velocity and pitch of the trim, at the given heading.
        let (_, _, psi) = state.euler();
        let mut s = state;
        s.vel = t.state.vel;
        s.e = model::euler_to_quaternion(0.0, t.theta, psi);
        s.rates = V3::zeros();
        let loads = model::loads(&airframe, &s, &t.controls, wind.steady_ned, V3::zeros());
        Ok(Aircraft {
            autopilot: Autopilot::new(&airframe, gains),
            airframe,
            state: s,
            wind,
            commands,
            controls: t.controls,
            loads,
            t: 0.0,
            gust: V3::zeros(),
        })
    }

    /// Air data as the autopilot sees it now.
    pub fn measurement(&self) -> Measurement {
        let air = model::air_data(&self.state, self.wind.steady_ned, self.gust);
        Measurement::of(&self.state, air.va)
    }

    /// One step of `DT`: measure, command, load, integrate, then advance the gusts (the next
    /// step's loads see them; turbulence is low-pass, a 10 ms lag is immaterial).
    pub fn step(&mut self) {
        let rot = self.state.rotation();
        let air = model::air_data_in(&rot, &self.state, self.wind.steady_ned, self.gust);
        let m = Measurement::with_rotation(&rot, &self.state, air.va);
        self.controls = self.autopilot.update(&self.commands, &m, DT);
        self.loads = model::loads_in(&self.airframe, &self.state, &self.controls, air);
        self.state = model::step(
            &self.airframe,
            &self.state,
            self.loads.force,
            self.loads.moment,
            DT,
        );
        self.gust = self.wind.step(air.va, DT);
        self.t += DT;
    }

    /// Steps until `t` has advanced by `seconds`.
    pub fn run(&mut self, seconds: f64) {
        let n = (seconds / DT).round() as u64;
        for _ in 0..n {
            self.step();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wind::Dryden;

    fn aircraft(wind: Wind) -> Aircraft {
        Aircraft::new(
            Airframe::aerosonde(),
            State::level(0.0, 0.0, 100.0, 0.0, 25.0),
            wind,
            &Design::default(),
        )
        .unwrap()
    }

    /// Runs `seconds`, recording one quantity every step.
    fn record(a: &mut Aircraft, seconds: f64, f: impl Fn(&Aircraft) -> f64) -> Vec<(f64, f64)> {
        let n = (seconds / DT).round() as usize;
        (0..n)
            .map(|_| {
                a.step();
                (a.t, f(a))
            })
            .collect()
    }

    /// Time after which the trace stays within `band` of `target`.
    fn settling_time(trace: &[(f64, f64)], target: f64, band: f64) -> f64 {
        trace
            .iter()
            .rev()
            .find(|(_, y)| (y - target).abs() > band)
            .map_or(0.0, |(t, _)| *t)
    }

    #[test]
    fn course_step_of_90_degrees() {
        let mut a = aircraft(Wind::calm());
        a.commands.course = 90f64.to_radians();
        let tr = record(&mut a, 40.0, |a| a.measurement().course.to_degrees());
        let ts = settling_time(&tr, 90.0, 0.02 * 90.0);
        let overshoot = tr.iter().map(|x| x.1).fold(f64::MIN, f64::max) - 90.0;
        eprintln!("course 0 -> 90 deg: settles (2%) in {ts:.2} s, overshoot {overshoot:.2} deg");
        assert!(ts < 15.0, "settles (2%) after {ts:.2} s");
        assert!(overshoot < 5.0, "overshoot {overshoot:.2} deg");
        assert!(
            (tr.last().unwrap().1 - 90.0).abs() < 0.05,
            "steady-state error"
        );
    }

    #[test]
    fn altitude_step_of_20_m() {
        let mut a = aircraft(Wind::calm());
        a.commands.altitude = 120.0;
        let tr = record(&mut a, 40.0, |a| a.measurement().altitude);
        let ts = settling_time(&tr, 120.0, 0.02 * 20.0);
        let peak = tr.iter().map(|x| x.1).fold(f64::MIN, f64::max) - 120.0;
        eprintln!("altitude +20 m: settles (2%) in {ts:.2} s, overshoot {peak:.2} m");
        assert!(ts < 10.0, "settles (2%) after {ts:.2} s");
        assert!(
            (tr.last().unwrap().1 - 120.0).abs() < 0.02,
            "steady-state error"
        );
        // The climb does not cost the airspeed more than a few m/s.
        let mut b = aircraft(Wind::calm());
        b.commands.altitude = 120.0;
        let va = record(&mut b, 10.0, |a| a.measurement().airspeed);
        let low = va.iter().map(|x| x.1).fold(f64::MAX, f64::min);
        eprintln!("altitude +20 m: lowest airspeed in the climb {low:.2} m/s");
        assert!(
            va.iter().all(|x| x.1 > 21.0),
            "airspeed held during the climb"
        );
    }

    #[test]
    fn airspeed_step_from_25_to_30() {
        let mut a = aircraft(Wind::calm());
        a.commands.airspeed = 30.0;
        let tr = record(&mut a, 40.0, |a| a.measurement().airspeed);
        let ts = settling_time(&tr, 30.0, 0.02 * 5.0);
        let peak = (tr.iter().map(|x| x.1).fold(f64::MIN, f64::max) - 30.0).max(0.0);
        eprintln!("airspeed 25 -> 30 m/s: settles (2%) in {ts:.2} s, overshoot {peak:.3} m/s");
        assert!(ts < 8.0, "settles (2%) after {ts:.2} s");
        assert!(
            (tr.last().unwrap().1 - 30.0).abs() < 0.01,
            "steady-state error"
        );
        let h = a.measurement().altitude;
        assert!((h - 100.0).abs() < 0.05, "altitude held: {h}");
    }

    #[test]
    fn crosswind_course_has_no_steady_state_error() {
        let mut a = aircraft(Wind::new(V3::new(0.0, 5.0, 0.0), None, 0));
        a.commands.course = 0.0;
        a.run(60.0);
        let m = a.measurement();
        assert!(
            m.course.to_degrees().abs() < 0.05,
            "course {}",
            m.course.to_degrees()
        );
        assert!((m.airspeed - 25.0).abs() < 0.02 && (m.altitude - 100.0).abs() < 0.05);
    }

    #[test]
    fn spiral_mode_is_held_in_calm_air_and_light_turbulence() {
        // Open loop the spiral mode diverges (+0.089 /s); the course loop must hold it.
        let mut a = aircraft(Wind::calm());
        let tr = record(&mut a, 300.0, |a| a.measurement().course.to_degrees());
        assert!(tr.iter().all(|x| x.1.abs() < 0.01));
        let mut b = aircraft(Wind::new(V3::zeros(), Some(Dryden::LIGHT), 42));
        let course = record(&mut b, 300.0, |a| a.measurement().course.to_degrees());
        let rms = (course.iter().map(|x| x.1 * x.1).sum::<f64>() / course.len() as f64).sqrt();
        let worst = course.iter().map(|x| x.1.abs()).fold(0.0, f64::max);
        eprintln!("light turbulence, 300 s: course rms {rms:.2} deg, worst {worst:.2} deg");
        assert!(rms < 3.0, "course rms {rms:.2} deg in light turbulence");
        assert!(course.iter().all(|x| x.1.abs() < 12.0));
        let m = b.measurement();
        assert!((m.altitude - 100.0).abs() < 5.0 && m.phi.abs() < 20f64.to_radians());
    }

    #[test]
    fn simulation_is_deterministic() {
        let mut a = aircraft(Wind::new(V3::new(2.0, -3.0, 0.0), Some(Dryden::LIGHT), 9));
        let mut b = aircraft(Wind::new(V3::new(2.0, -3.0, 0.0), Some(Dryden::LIGHT), 9));
        a.commands.course = 1.0;
        b.commands.course = 1.0;
        a.run(30.0);
        b.run(30.0);
        assert_eq!(a.state, b.state);
    }
}

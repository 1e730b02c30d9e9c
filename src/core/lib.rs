//! cotiming-core: the mathematics of McLain & Beard, "Coordination Variables, Coordination
//! Functions, and Cooperative Timing Missions" (JGCD 2005), with the corrections the project
//! makes to the paper ([`design`]). Pure: no IO, no clocks, no threads; time is an argument,
//! and the same inputs give the same outputs bit for bit, on every UAV of a team.
//!
//! In the paper's order, each layer using only those before it:
//! - [`geom`], [`quadrature`]: plane geometry in the local north/east frame, Gauss-Kronrod rules;
//! - [`exposure`]: a path's exposure to radar threats, in closed form;
//! - [`dts`]: the dynamic trajectory smoother (length-preserving corners, the unicycle's paths);
//! - [`wpp`]: the waypoint path planner (Voronoi graph, k best walks, flyable candidates);
//! - [`cf`]: coordination functions (the cost of arriving at each time);
//! - [`cm`]: the coordination manager (the team's optimal coordination variable, exactly);
//! - [`team`]: the agreement protocol that brings every member the same functions and so
//!   the same decision, as a state machine over an unreliable network.
//!
//! With the `test-kit` feature, `testkit` holds the oracles the tests compare against and a
//! field-study harness; nothing here uses it outside tests.

#[doc = include_str!("DESIGN.md")]
pub mod design {}

pub mod cf;
pub mod cm;
pub mod dts;
pub mod exposure;
pub mod geom;
pub mod quadrature;
pub mod team;
#[cfg(any(test, feature = "test-kit"))]
pub mod testkit;
pub mod time;
pub mod wpp;

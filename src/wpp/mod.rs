//! Waypoint Path Planner: Voronoi graph of the threats, edge costs, k best walks.

pub mod voronoi;
pub mod walks;

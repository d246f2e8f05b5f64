//! Per-chunk and per-episode features. For now: vx300s kinematics, shared by the synthetic
//! generator (rendering) and, later, the motion metrics.

pub mod kinematics;

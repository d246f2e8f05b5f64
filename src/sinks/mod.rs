//! Writers of dataset formats, each self-contained: Robomimic HDF5, LeRobot v3, and the
//! statistics LeRobot stores.

pub mod lerobot;
pub mod mp4;
pub mod quantiles;
pub mod robomimic;
pub mod stats;
pub mod video;

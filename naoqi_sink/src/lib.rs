//! Speech duration, time-slicing, beats on the words, safety filter (limits, speed,
//! self-collision), robot backends.
pub mod backend;
pub mod beats;
pub mod cli;
pub mod config;
pub mod duration;
pub mod follow;
pub mod known_robots;
pub mod naoqi;
pub mod node;
pub mod persist;
pub mod readback;
pub mod rhythm;
pub mod robot;
pub mod safety;
pub mod self_collision;
pub mod sim;
pub mod slicing;
pub mod timing;
pub mod voice;

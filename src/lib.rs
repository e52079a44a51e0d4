//! pickcell: a robot-cell controller for vision-guided bin picking.
//!
//! Layers, with dependencies pointing downward: [`spatial`] → [`model`] → [`kinematics`] →
//! [`ik`] → [`cli`]. [`files`] (atomic whole-file writes) and [`json_text`] (the NaN/Infinity
//! pre-pass of JSON input) sit below them all and use nothing of the crate.
// Frames are written into names (`base_T_tcp`), as the conventions require.
#![allow(non_snake_case)]

pub mod calibration;
pub mod cell;
pub mod cli;
pub mod collision;
pub mod files;
pub mod ik;
pub mod json_text;
pub mod kinematics;
pub mod model;
pub mod perception;
pub mod sim;
pub mod spatial;
pub mod trajectory;
pub mod viz;

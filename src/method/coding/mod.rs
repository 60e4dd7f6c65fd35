//! From joint positions to the paper's spatial transformation features and time properties: the
//! canonical skeleton and the rules' references and thresholds, the body frame each rule is
//! measured in, the five relations that give a joint its space code a frame, and the runs of
//! those codes (noise spaces, transformation speed).

pub mod body_frame;
pub mod relations;
pub mod runs;
pub mod skeleton;

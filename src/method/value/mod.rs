//! The `motion_features` value: what a clip's coding gives (`features`, computed from a
//! `recording` under `params`), the compact trajectory kept for re-ranking (`trajectory`), its
//! stored bytes (`format`, their one owner), its JSON text form (`text`), and the zero-copy view
//! of stored bytes the distances read (`view`).

pub mod features;
pub mod format;
pub mod params;
pub mod recording;
pub mod text;
pub mod trajectory;
pub mod view;

//! Where observations come from: skeleton sources, importers of real recordings, camera
//! sources, the markerless pose source and the glove-colour classifier (`gesticulate/hands`).
//!
//! Pure cores ([`import`], [`recording`], [`source`], [`render`]) are tested on plain
//! values; [`node`] binds them to the bus, [`cli`] to the command line.

// The skeleton/pose CSV lives in the runtime; re-exported so importers read the same types.
pub use gesticulate_runtime::csv;

pub mod camera;
pub mod camera_pose;
pub mod cli;
pub mod glove;
pub mod hands_csv;
pub mod image;
pub mod import;
pub mod node;
pub mod recording;
pub mod render;
pub mod source;

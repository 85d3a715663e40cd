//! All GPU code lives here: device setup, the panel pipelines and their `.wgsl` shaders
//! (`shaders/`), off-screen targets, and the one bridge to egui's wgpu renderer.
//! The numeric core never sees any of it; the app hands it plain [`scene::Scene`]s.

pub mod bridge;
pub mod gpu;
pub mod panel;
pub mod scene;
pub mod ui_mesh;

pub use gpu::{Gpu, Offscreen, RenderError};
pub use panel::PanelRenderer;
pub use scene::{Heatmap, LineVertex, Prim, Scene};

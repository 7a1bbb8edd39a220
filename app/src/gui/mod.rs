//! The therapist console (egui/eframe): a library, driven by tests through the real
//! [`TherapistApp`]; `tonus` with no subcommand opens it.
//!
//! - `app`: state, logic and actions; `panels`: the layout; `params`: the parameter controls;
//! - `workspace_view`, `patient_view`, `metrics_view`: the drawings;
//! - `traces`: ring buffers of the plotted series with min/max decimation;
//! - `theme`: colours and type for a clinic.

pub mod app;
pub mod metrics_view;
pub mod panels;
pub mod params;
pub mod patient_view;
pub mod replay;
pub mod theme;
pub mod traces;
pub mod workspace_view;

pub use crate::live::DeviceChoice;
pub use app::{GuiConfig, Notice, TherapistApp};

/// Opens the therapist window and runs until it is closed.
///
/// # Errors
/// When no window can be opened (no display, no OpenGL).
pub fn run(cfg: GuiConfig) -> anyhow::Result<()> {
    run_with(cfg, None)
}

/// Opens the therapist window, replaying `replay` when given.
///
/// # Errors
/// When no window can be opened (no display, no OpenGL).
pub fn run_with(cfg: GuiConfig, replay: Option<std::path::PathBuf>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("Tonus — therapist console")
            .with_inner_size([1600.0, 960.0]),
        // Software OpenGL works everywhere, including under Xvfb with Mesa.
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    eframe::run_native(
        "Tonus",
        options,
        Box::new(move |cc| {
            theme::apply(&cc.egui_ctx);
            let mut app = TherapistApp::new(cfg);
            if let Some(p) = &replay {
                app.open_replay(p);
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the therapist window: {e}"))
}

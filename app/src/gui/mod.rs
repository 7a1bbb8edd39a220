//! The therapist console (egui/eframe): a library, driven by tests through the real
//! [`TherapistApp`]; `tonus` with no subcommand opens it.
//!
//! - `app`: the state (idle, live or replay: one `Mode`) and the per-frame logic;
//! - `actions`: start, pause, stop, stage, emergency stop and reset, edits and notes;
//!   `playback`: open, play, seek and close a replay (`replay`: the recording being replayed);
//! - `panels`: the layout, with `header` (top and status bars), `plots`, `timeline` (the
//!   replay's) and `params` (the parameter controls);
//! - `workspace_view`, `patient_view`, `metrics_view`: the drawings;
//! - `patients`: the data folder's patient picker (search, add) and the progress view (trend
//!   plots); `plan_run`: the plan chooser and a plan run block by block (skip, extend, take over);
//! - `traces`: ring buffers of the plotted series with min/max decimation;
//! - `labels`: the names the therapist reads; `theme`: colours and type for a clinic.
//!
//! Imports go one way: `app` knows only the session (`live`), `replay` and `traces`; the modules
//! that act or draw read `app`, the names in `labels` and the drawings below them, and nothing
//! imports `panels`, so there is no cycle.

mod actions;
pub mod app;
mod header;
pub mod labels;
pub mod metrics_view;
pub mod panels;
pub mod params;
pub mod patient_view;
pub mod patients;
pub mod plan_run;
mod playback;
mod plots;
pub mod replay;
pub mod theme;
mod timeline;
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
            // A signal wakes an idle window, so that it notices and closes.
            crate::signals::cooperate();
            let ctx = cc.egui_ctx.clone();
            crate::signals::on_interrupt(move || ctx.request_repaint());
            let mut app = TherapistApp::new(cfg);
            if let Some(p) = &replay {
                app.open_replay(p);
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the therapist window: {e}"))
}

//! The therapist console (egui/eframe): a library, driven by tests through the real
//! [`TherapistApp`]; `tonus` with no subcommand opens it.
//!
//! The console is made of views, each owning its state and drawing itself, and the session
//! they act on:
//!
//! - `session`: the mode (idle, live or replay), the protocol as edited, the data the views
//!   read, the plans and the data folder, and the actions on them (`live`, `assess`,
//!   `playback`, `plan`, `patients`, `edit`), each returning a [`notice::Outcome`];
//! - `action`: what the therapist asks for, as values; `notice`: what the console tells back;
//! - the views: `controls` (session controls, safety, notes), `stage_view`, `params` (with
//!   `widgets`), `assess_view`, `plan_run`, `patients` (the picker), `progress`, `timeline`
//!   (File → Open and the replay's timeline), `live_view` (workspace, live numbers), `plots`,
//!   `metrics_view`, `patient_window`, `header` (top and status bars);
//! - `app`: [`TherapistApp`], the views and the session, the layout, and the one handler
//!   ([`TherapistApp::apply`]) that applies the views' actions to the session;
//! - the drawings below the views: `workspace_view`, `patient_view`; `replay` (the recording
//!   being replayed), `traces` (ring buffers with min/max decimation), `labels`, `theme`,
//!   `config` ([`GuiConfig`]).
//!
//! Imports go one way: the drawings and the session know no view, the views know the session,
//! the actions and the drawings but not each other's fields, and only this file imports `app`.

pub mod action;
mod app;
mod assess_view;
pub mod config;
mod controls;
mod header;
pub mod labels;
mod live_view;
pub mod metrics_view;
pub mod notice;
mod params;
pub mod patient_view;
mod patient_window;
mod patients;
mod plan_run;
mod plots;
mod progress;
pub mod replay;
mod session;
mod stage_view;
pub mod theme;
mod timeline;
pub mod traces;
mod widgets;
pub mod workspace_view;

pub use crate::live::DeviceChoice;
pub use action::Action;
pub use app::TherapistApp;
pub use config::GuiConfig;
pub use notice::Notice;
pub use session::{AssessmentResult, FolderView, PlanChoice, clock_text};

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

//! `tonus bench gui`: the console's frame time with 60 s of 1 kHz traces on screen, and the
//! telemetry lag from control tick to drawn frame in a live simulated session. Headless: egui
//! runs and tessellates each frame on the CPU exactly as in the window, without a GPU.

use crate::gui::{GuiConfig, TherapistApp, theme};
use anyhow::{Context, Result};
use control_core::model::stage::Stage;
use control_core::runtime::{LoopStats, MonotonicClock, Pacer};
use control_core::session::Sample;
use control_core::session::runner::{HeadlessRunner, SessionSetup};
use control_core::{Mat2, Mat2Ext};
use serde::Serialize;
use std::time::Instant;

/// Runs one headless frame of `app` in `ctx` at `size` and returns its CPU time, s.
fn frame(ctx: &egui::Context, app: &mut TherapistApp, size: egui::Vec2, t_secs: f64) -> f64 {
    let start = Instant::now();
    let input = egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, size)),
        time: Some(t_secs),
        ..Default::default()
    };
    let out = ctx.run_ui(input, |ui| app.ui(ui));
    let prims = ctx.tessellate(out.shapes, out.pixels_per_point);
    std::hint::black_box(prims);
    start.elapsed().as_secs_f64()
}

/// `bench gui --json`.
#[derive(Debug, Serialize)]
pub struct GuiBenchJson {
    /// Frame CPU time with 60 s of 1 kHz traces on screen.
    pub static_60s_traces: FrameTimesJson,
    /// Frame CPU time in a live simulated session at 60 frames per second.
    pub live: FrameTimesJson,
    /// From control tick to drawn frame in the live session.
    pub telemetry_lag: LagJson,
}

/// Frame CPU times, ms.
#[derive(Debug, Serialize)]
pub struct FrameTimesJson {
    /// Frames drawn.
    pub frames: u64,
    /// Median.
    pub p50_ms: f64,
    /// 95th percentile.
    pub p95_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Longest.
    pub max_ms: f64,
}

impl FrameTimesJson {
    fn of(s: &LoopStats) -> Self {
        Self {
            frames: s.ticks,
            p50_ms: s.quantile_us(0.5) / 1000.0,
            p95_ms: s.quantile_us(0.95) / 1000.0,
            p99_ms: s.quantile_us(0.99) / 1000.0,
            max_ms: s.max_error_secs * 1000.0,
        }
    }
}

/// Telemetry lag, ms.
#[derive(Debug, Serialize)]
pub struct LagJson {
    /// Frames measured.
    pub frames: u64,
    /// Median.
    pub p50_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Longest.
    pub max_ms: f64,
}

/// 60 s of a simulated active-assistive session.
fn recorded_minute() -> Result<Vec<Sample>> {
    let cfg = GuiConfig::simulator();
    let setup = SessionSetup {
        robot: cfg.robot,
        protocol: cfg.protocol,
        patient: control_core::config::PatientConfig::builtin("healthy")?,
        stage: Stage::ActiveAssistive,
        duration_secs: 60.0,
        seed: 1,
        patient_pseudonym: "bench".into(),
        faults: Vec::new(),
    };
    let mut runner = HeadlessRunner::new(setup).context("simulator")?;
    let mut samples = Vec::with_capacity(60_000);
    while let Some(s) = runner.step() {
        samples.push(s);
    }
    Ok(samples)
}

/// Runs the benchmark; returns its summary.
///
/// # Errors
/// When the simulator or a live session cannot start.
pub fn bench_gui(live_secs: f64, frames: u32) -> Result<GuiBenchJson> {
    let size = egui::vec2(1600.0, 960.0);
    // 1. Frame time with a full minute of traces on screen (60 s window).
    let ctx = egui::Context::default();
    theme::apply(&ctx);
    let mut app = TherapistApp::new(GuiConfig::simulator());
    let samples = recorded_minute()?;
    app.show_samples(&samples, Mat2::diag(20.0, 400.0));
    app.set_window_secs(60.0);
    let mut static_frames = LoopStats::default();
    for i in 0..frames {
        static_frames.record(frame(&ctx, &mut app, size, f64::from(i) / 60.0));
    }
    // 2. A live simulated session at 60 frames per second: frame time and telemetry lag.
    let ctx = egui::Context::default();
    theme::apply(&ctx);
    let dir = std::env::temp_dir().join(format!("tonus-bench-gui-{}", std::process::id()));
    let mut cfg = GuiConfig::simulator();
    cfg.sessions_dir.clone_from(&dir);
    let mut app = TherapistApp::new(cfg);
    app.set_duration_secs(live_secs + 5.0);
    app.set_window_secs(60.0);
    app.start();
    anyhow::ensure!(app.is_running(), "the live session did not start: {:?}", app.notice());
    let start = Instant::now();
    let mut live_frames = LoopStats::default();
    // 60 frames a second, paced by the control loop's pacer (sleep only).
    let mut pacer = Pacer::new(MonotonicClock::new(), 1.0 / 60.0, 0.0, f64::INFINITY);
    pacer.wait();
    while start.elapsed().as_secs_f64() < live_secs {
        live_frames.record(frame(&ctx, &mut app, size, start.elapsed().as_secs_f64()));
        pacer.wait();
    }
    let lag = app.lag_stats().clone();
    app.stop();
    let _ = std::fs::remove_dir_all(&dir);
    Ok(GuiBenchJson {
        static_60s_traces: FrameTimesJson::of(&static_frames),
        live: FrameTimesJson::of(&live_frames),
        telemetry_lag: LagJson {
            frames: lag.ticks,
            p50_ms: lag.quantile_us(0.5) / 1000.0,
            p99_ms: lag.quantile_us(0.99) / 1000.0,
            max_ms: lag.max_error_secs * 1000.0,
        },
    })
}

//! The plan section of the controls: the chooser (the shipped plan and the data folder's
//! `plans/*.ron`) when idle, and during a session the plan run block by block — "block 3 of 6,
//! 2:10 left" — with the therapist's skip, extend and take over. The session runs the plan.

use super::action::{Action, PlanAction};
use super::labels::stage_title;
use super::session::{Session, clock_text};
use super::theme;
use control_core::config::Plan;
use control_core::session::plan::{PlanPosition, PlanState};
use egui::RichText;

/// The plan section: the chooser when idle, the running plan during a session.
pub fn plan_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    ui.heading("Plan");
    let running = s.is_running();
    if let (true, Some(plan)) = (running, s.session_plan()) {
        match s.plan_position() {
            Some(p) => running_ui(ui, s, plan, &p, out),
            None if s.plan_state() == Some(PlanState::TakenOver) => {
                ui.label(format!("\"{}\" taken over: stages and settings by hand.", plan.name));
            }
            None => {
                ui.label(format!("\"{}\" starting…", plan.name));
            }
        }
        return;
    }
    ui.add_enabled_ui(!running, |ui| {
        let chosen = s.chosen_plan().map_or_else(|| "none: stages by hand".to_owned(), |c| c.label.clone());
        let mut pick = s.plan_choice();
        egui::ComboBox::from_label("plan").selected_text(chosen).width(250.0).show_ui(ui, |ui| {
            ui.selectable_value(&mut pick, None, "none: stages by hand");
            for (i, c) in s.plans().iter().enumerate() {
                ui.selectable_value(&mut pick, Some(i), &c.label);
            }
        });
        if pick != s.plan_choice() {
            out.push(Action::Plan(PlanAction::Choose(pick)));
        }
    });
    match s.chosen_plan().map(|c| &c.plan) {
        Some(Ok(plan)) => blocks_ui(ui, plan),
        Some(Err(why)) => {
            ui.label(RichText::new(format!("cannot be used: {why}")).color(theme::STOP_RED));
        }
        None => {}
    }
}

/// The running plan: its block and time left, and the therapist's buttons.
fn running_ui(ui: &mut egui::Ui, s: &Session, plan: &Plan, p: &PlanPosition, out: &mut Vec<Action>) {
    ui.label(RichText::new(format!("\"{}\"", plan.name)).size(15.0));
    ui.label(
        RichText::new(format!("block {} of {}, {} left", p.block, p.blocks, clock_text(p.block_left_secs)))
            .size(20.0)
            .strong()
            .color(theme::TARGET),
    );
    let held = s.telemetry().is_some_and(|t| t.paused || t.trip.is_some());
    ui.label(format!(
        "{} · plan {} left{}",
        stage_title(p.stage),
        clock_text(p.plan_left_secs),
        if held { " · plan clock held" } else { "" }
    ));
    if plan.blocks[p.block - 1].progression.is_some() {
        ui.label(format!(
            "assist as needed: force dead band {:.2} N (lower is more help)",
            s.protocol().command.dead_band_n
        ));
    }
    ui.horizontal(|ui| {
        if ui.button(RichText::new("Skip block").size(16.0)).clicked() {
            out.push(Action::Plan(PlanAction::Skip));
        }
        if ui.button(RichText::new("+1 min").size(16.0)).clicked() {
            out.push(Action::Plan(PlanAction::Extend(60.0)));
        }
        if ui.button(RichText::new("Take over").size(16.0)).clicked() {
            out.push(Action::Plan(PlanAction::TakeOver));
        }
    });
}

/// The chosen plan's blocks (the first eight).
fn blocks_ui(ui: &mut egui::Ui, plan: &Plan) {
    ui.label(
        RichText::new(format!("{} blocks, {} — Start runs it", plan.blocks.len(), clock_text(plan.duration_secs())))
            .size(14.0),
    );
    for (i, b) in plan.blocks.iter().enumerate().take(8) {
        let rule = if b.progression.is_some() { ", assist as needed" } else { "" };
        ui.label(
            RichText::new(format!("{}. {} {}{rule}", i + 1, stage_title(b.stage), clock_text(b.duration_secs)))
                .size(13.0),
        );
    }
    if plan.blocks.len() > 8 {
        ui.label(RichText::new(format!("… and {} more", plan.blocks.len() - 8)).size(13.0));
    }
}

//! `egui_kittest` tests that drive the real console (`TherapistApp::ui`), with live sessions on
//! the simulator in real time (generous timeouts; behaviour is asserted, not timing), and image
//! snapshots of the therapist and patient windows (rendered with wgpu; lavapipe in CI).
#![allow(clippy::too_many_lines, reason = "a test walks one clinical scenario from start to end, click by click")]

use control_core::config::{PatientConfig, Protocol};
use control_core::model::stage::Stage;
use control_core::runtime::safety::TripCause;
use control_core::session::runner::{HeadlessRunner, SessionSetup};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tonus_app::gui::patient_view::{PatientScene, PatientState, patient_ui};
use tonus_app::gui::{GuiConfig, TherapistApp, theme};

const SIZE: [f32; 2] = [1600.0, 960.0];

fn temp_sessions(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tonus-gui-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn console(name: &str) -> Harness<'static, TherapistApp> {
    let mut cfg = GuiConfig::simulator();
    cfg.sessions_dir = temp_sessions(name);
    console_with(cfg)
}

fn console_with(cfg: GuiConfig) -> Harness<'static, TherapistApp> {
    Harness::builder()
        .with_size(SIZE)
        .with_step_dt(1.0 / 60.0)
        .with_context_setup(theme::apply)
        .build_ui_state(|ui, app: &mut TherapistApp| app.ui(ui), TherapistApp::new(cfg))
}

/// Steps the harness until `cond` holds, for at most 10 s of wall time.
fn step_until(h: &mut Harness<'_, TherapistApp>, what: &str, cond: impl Fn(&TherapistApp) -> bool) {
    let until = Instant::now() + Duration::from_secs(10);
    while !cond(h.state()) {
        assert!(Instant::now() < until, "timed out waiting for {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Opens a collapsing section of the controls panel: by its header (a stiffness row may carry
/// the same label), scrolled into view first.
fn open_section(h: &mut Harness<'_, TherapistApp>, name: &str) {
    let header = egui::accesskit::Role::DisclosureTriangle;
    h.get_by_role_and_label(header, name).scroll_to_me();
    h.run_steps(10);
    h.get_by_role_and_label(header, name).click();
    h.run_steps(10);
}

fn start(h: &mut Harness<'_, TherapistApp>) {
    // The controls panel scrolls: a test that went down to a section first comes back up.
    h.get_by_label("Start").scroll_to_me();
    h.run_steps(5);
    h.get_by_label("Start").click();
    h.step();
    assert!(h.state().is_running(), "{:?}", h.state().notice());
    step_until(h, "telemetry", |a| a.telemetry().is_some());
}

#[test]
fn each_stage_by_click_and_by_key() {
    let mut h = console("stages");
    h.step();
    for (label, stage) in [
        ("2  Active-assistive", Stage::ActiveAssistive),
        ("3  Active", Stage::Active),
        ("4  Resistive", Stage::Resistive),
        ("5  Force training", Stage::ForceTraining),
        ("6  Reach", Stage::Reach),
        ("1  Passive", Stage::Passive),
    ] {
        h.get_by_label(label).click();
        h.step();
        assert_eq!(h.state().stage(), stage, "click {label}");
    }
    for (key, stage) in [
        (egui::Key::Num3, Stage::Active),
        (egui::Key::Num2, Stage::ActiveAssistive),
        (egui::Key::Num4, Stage::Resistive),
        (egui::Key::Num5, Stage::ForceTraining),
        (egui::Key::Num6, Stage::Reach),
        (egui::Key::Num1, Stage::Passive),
    ] {
        h.key_press(key);
        h.step();
        assert_eq!(h.state().stage(), stage, "key {key:?}");
    }
    // In a running session the stage reaches the control loop (bumpless: the blend ramps).
    start(&mut h);
    h.key_press(egui::Key::Num2);
    h.step();
    step_until(&mut h, "the loop in active-assistive", |a| {
        a.telemetry().is_some_and(|t| t.sample.stage == Stage::ActiveAssistive)
    });
    h.state_mut().stop();
}

#[test]
fn start_and_stop_record_a_session() {
    let mut h = console("start-stop");
    start(&mut h);
    step_until(&mut h, "half a second of samples", |a| a.telemetry().is_some_and(|t| t.sample.t_secs > 0.5));
    h.get_by_label("Stop").click();
    h.step();
    assert!(!h.state().is_running());
    let ended = h.state().ended().expect("ended").clone();
    assert!(ended.samples > 400, "{}", ended.samples);
    let session = tonus_app::disk::files::load_session(&ended.out).expect("the recording opens");
    assert_eq!(session.samples.len() as u64, ended.samples);
    assert!(session.events.iter().any(|e| matches!(&e.kind,
        control_core::session::EventKind::Ended { reason } if reason.contains("stopped"))));
}

#[test]
fn a_console_on_a_data_folder_registers_its_sessions() {
    use tonus_app::disk::registry::{DataFolder, Patient};
    let dir = temp_sessions("data-folder");
    let p = Patient { pseudonym: "P-000".into(), affected_side: None, notes: String::new(), created_unix_secs: 0 };
    DataFolder::open(&dir).expect("data folder").add_patient(&p).expect("patient");
    let mut cfg = GuiConfig::simulator();
    cfg.sessions_dir = dir.join("sessions");
    cfg.data_dir = Some(dir.clone());
    let mut h = console_with(cfg);
    start(&mut h);
    step_until(&mut h, "half a second of samples", |a| a.telemetry().is_some_and(|t| t.sample.t_secs > 0.5));
    h.get_by_label("Stop").click();
    h.step();
    // Registered on a thread of its own; the console says so when it is done.
    step_until(&mut h, "the registration", |a| {
        a.notice().is_some_and(|n| format!("{n:?}").contains("registered as sessions/"))
    });
    let folder = DataFolder::open(&dir).expect("open");
    let sessions = folder.registry().sessions_of("P-000").expect("sessions");
    assert_eq!(sessions.len(), 1, "{sessions:?}");
    assert!(dir.join(&sessions[0].file).is_file());
}

#[test]
fn the_emergency_stop_latches_and_start_is_refused_until_reset() {
    let mut h = console("estop");
    start(&mut h);
    h.key_press(egui::Key::Space);
    h.step();
    step_until(&mut h, "the trip in the loop", |a| {
        a.telemetry().is_some_and(|t| t.trip.is_some_and(|t| t.cause() == TripCause::EmergencyStop))
    });
    assert!(h.state().is_latched());
    h.get_by_label("Stop").click();
    h.step();
    // Start is refused while latched.
    h.state_mut().start();
    assert!(!h.state().is_running());
    assert!(matches!(h.state().notice(), Some(tonus_app::gui::Notice::Error(s)) if s.contains("reset")));
    // Reset asks for confirmation; cancel keeps the latch.
    h.get_by_label("Reset safety trip…").click();
    h.run_steps(2);
    h.get_by_label("Cancel").click();
    h.step();
    assert!(h.state().is_latched());
    h.get_by_label("Reset safety trip…").click();
    h.run_steps(2);
    h.get_by_label("Confirm reset").click();
    h.step();
    assert!(!h.state().is_latched());
    start(&mut h);
    h.state_mut().stop();
    // Escape stops too, also with no session running.
    h.key_press(egui::Key::Escape);
    h.step();
    assert!(h.state().is_latched());
}

#[test]
fn parameter_edits_reach_the_controller() {
    let mut h = console("params");
    start(&mut h);
    let before = h.state().telemetry().expect("telemetry").mech_stiffness_n_per_m;
    // With five stages the controls panel is taller than the window while a session runs: the
    // mechanical stiffness sits at its lower edge, under the plots. The therapist scrolls the
    // panel down first.
    h.get_by_label("increase Mechanical stiffness").scroll_down();
    h.run_steps(10);
    h.get_by_label("increase Mechanical stiffness").click();
    h.step();
    step_until(&mut h, "the new mechanical stiffness in the loop", |a| {
        a.telemetry().is_some_and(|t| (t.mech_stiffness_n_per_m - (before + 5.0)).abs() < 1e-9)
    });
    // The passive stage's stiffness along the path (y): the control stiffness in the loop.
    let along = Protocol::seed000().stage_stiffness.get(Stage::Passive).movement_n_per_m;
    h.get_by_label("increase Passive, along").click();
    h.step();
    step_until(&mut h, "the new control stiffness in the loop", |a| {
        a.telemetry().is_some_and(|t| (t.control_stiffness_n_per_m.m22 - (along + 10.0)).abs() < 1e-6)
    });
    h.state_mut().stop();
    let ended = h.state().ended().expect("ended");
    let names: Vec<String> = ended
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            control_core::session::EventKind::ParameterEdit { name, .. } => Some(name.clone()),
            _ => None,
        })
        .collect();
    assert!(names.contains(&"mech_stiffness_n_per_m".to_owned()), "{names:?}");
    assert!(names.contains(&"passive.movement_n_per_m".to_owned()), "{names:?}");
}

#[test]
fn force_trainings_law_is_live_its_circle_waits_and_too_much_force_is_refused() {
    let mut h = console("force-law");
    start(&mut h);
    h.key_press(egui::Key::Num5);
    h.step();
    step_until(&mut h, "the loop in force training", |a| {
        a.telemetry().is_some_and(|t| t.sample.stage == Stage::ForceTraining)
    });
    open_section(&mut h, "Force training");
    // The circle applies to the next session: its steppers are disabled while one runs.
    let radius_before = h.state().protocol().force_training.path.radius_m;
    h.get_by_label("increase Circle radius").scroll_to_me();
    h.run_steps(10);
    h.get_by_label("increase Circle radius").click();
    h.step();
    assert!((h.state().protocol().force_training.path.radius_m - radius_before).abs() < 1e-12);
    // The desired force is live: 30 N → 40 N (the cap, 2/3 of the 60 N force limit) is taken
    // step by step, 41 N is refused with a notice.
    h.get_by_label("increase Desired force").scroll_to_me();
    h.run_steps(10);
    for _ in 0..11 {
        h.get_by_label("increase Desired force").click();
        // Apart in time, or egui takes two clicks as one double click.
        h.run_steps(30);
    }
    let desired = h.state().protocol().force_training.desired_force;
    assert_eq!(desired, control_core::config::ForceProfile::Rotating { amplitude_n: 40.0 });
    assert!(
        matches!(h.state().notice(), Some(tonus_app::gui::Notice::Error(s)) if s.contains("refused")),
        "{:?}",
        h.state().notice()
    );
    step_until(&mut h, "the 40 N desired force in the loop", |a| {
        a.telemetry().is_some_and(|t| t.sample.stage == Stage::ForceTraining && t.sample.desired_force_n.norm() > 35.0)
    });
    h.state_mut().stop();
    let ended = h.state().ended().expect("ended");
    let edits: Vec<f64> = ended
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            control_core::session::EventKind::ParameterEdit { name, value }
                if name == "force_training.desired_force.amplitude_n" =>
            {
                Some(*value)
            }
            _ => None,
        })
        .collect();
    assert_eq!(edits, (31..=40).map(f64::from).collect::<Vec<_>>());
}

#[test]
fn an_impedance_assessment_from_the_console_is_recorded_and_drawn() {
    let mut h = console("assess");
    h.step();
    open_section(&mut h, "Impedance assessment");
    h.get_by_label("Assess on the simulator").scroll_to_me();
    h.run_steps(10);
    h.get_by_label("Assess on the simulator").click();
    h.run_steps(3);
    let a = h.state().assessment().expect("an assessment").clone();
    let truth = a.truth.expect("the virtual patient's impedance");
    let k = a.fit.stiffness_n_per_m;
    let scale = truth.stiffness_n_per_m.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(
        (k - truth.stiffness_n_per_m).iter().all(|e| e.abs() < 0.05 * scale),
        "{k:?} vs {:?}",
        truth.stiffness_n_per_m
    );
    // Recorded as a session with the assessment as an event, and the numbers are shown.
    let session = tonus_app::disk::files::load_session(&a.file).expect("the assessment's session");
    assert!(session.events.iter().any(|e| matches!(e.kind, control_core::session::EventKind::Assessment { .. })));
    assert!(h.query_by_label_contains("principal").is_some(), "the principal stiffness is shown");
    // The reach's robot damping is set for the assessed patient: its impedance along the path.
    open_section(&mut h, "Reach");
    h.get_by_label("ζ 1.0").scroll_to_me();
    h.run_steps(10);
    h.get_by_label("ζ 1.0").click();
    h.run_steps(3);
    h.get_by_label("Patient impedance from the last assessment").click();
    h.run_steps(3);
    let reach = h.state().protocol().reach;
    let u = h.state().protocol().trajectory.movement_dir();
    assert_eq!(reach.damping, control_core::config::DampingLaw::Fixed { zeta: 1.0 });
    assert!((reach.human.stiffness_n_per_m - u.dot(&(k * u))).abs() < 1e-9, "{reach:?}");
    // Refused while a session runs.
    start(&mut h);
    h.state_mut().assess();
    assert!(matches!(h.state().notice(), Some(tonus_app::gui::Notice::Error(s)) if s.contains("refused")));
    h.state_mut().stop();
}

#[test]
fn the_patient_window_opens_and_closes() {
    let mut h = console("patient");
    h.step();
    assert!(h.query_by_label("patient view").is_none());
    h.get_by_label("Show patient window").click();
    h.step();
    h.step();
    assert!(h.state().patient_window_open());
    assert!(h.query_by_label("patient view").is_some(), "the patient viewport is shown");
    h.get_by_label("Show patient window").click();
    h.step();
    h.step();
    assert!(!h.state().patient_window_open());
    assert!(h.query_by_label("patient view").is_none());
}

#[test]
fn the_console_shows_the_approach_and_its_target_waits() {
    // Passive → force training: the circle is 150 mm away, so the robot first brings the hand
    // there (5.6 s at 50 mm/s); meanwhile the stage bar says so and fills, and the target
    // stands still.
    let mut h = console("approach");
    start(&mut h);
    h.key_press(egui::Key::Num5);
    h.step();
    step_until(&mut h, "the approach under way", |a| {
        a.telemetry().is_some_and(|t| t.approach.is_some_and(|a| a.elapsed_secs > 0.5))
    });
    let first = *h.state().telemetry().expect("telemetry");
    let a = first.approach.expect("approach");
    assert_eq!(a.stage, Stage::ForceTraining);
    assert!((a.distance_m() - 0.15).abs() < 0.01, "{a:?}");
    h.run_steps(2);
    // The stage bar says what happens (`get_by_label_contains` panics when nothing matches).
    let _bar = h.get_by_label_contains("approaching the Force training path: 15");
    step_until(&mut h, "the approach further on", |a| {
        a.telemetry().is_some_and(|t| t.approach.is_some_and(|b| b.elapsed_secs > a_elapsed(&first) + 0.5))
    });
    let later = *h.state().telemetry().expect("telemetry");
    // (To the last bits of a double: the held clock is the time less the time held.)
    let crept = (later.sample.target_m - first.sample.target_m).norm();
    assert!(crept < 1e-9, "the target waits: it moved {crept} m");
    assert!(later.approach.expect("approach").progress() > a.progress());
    step_until(&mut h, "the approach's end", |a| a.telemetry().is_some_and(|t| t.approach.is_none()));
    h.state_mut().stop();
    let ended = h.state().ended().expect("ended");
    let kinds: Vec<&control_core::session::EventKind> = ended.events.iter().map(|e| &e.kind).collect();
    assert!(
        kinds.iter().any(|k| matches!(
            k,
            control_core::session::EventKind::ApproachStarted { stage: Stage::ForceTraining, .. }
        )),
        "{kinds:?}"
    );
    assert!(
        kinds.iter().any(|k| matches!(k, control_core::session::EventKind::ApproachEnded { completed: true, .. })),
        "{kinds:?}"
    );
}

fn a_elapsed(t: &control_core::runtime::Telemetry) -> f64 {
    t.approach.map_or(0.0, |a| a.elapsed_secs)
}

/// A deterministic console: 20 s of a simulated session shown as recorded.
fn snapshot_console() -> Harness<'static, TherapistApp> {
    let cfg = GuiConfig::simulator();
    let setup = SessionSetup {
        robot: cfg.robot.clone(),
        protocol: cfg.protocol.clone(),
        patient: PatientConfig::builtin("healthy").expect("patient"),
        stage: Stage::Passive,
        duration_secs: 20.0,
        seed: 3,
        patient_pseudonym: "P-014".into(),
        faults: Vec::new(),
    };
    let mut runner = HeadlessRunner::new(setup).expect("runner");
    let mut samples = Vec::new();
    while let Some(s) = runner.step() {
        samples.push(s);
    }
    let k = runner.last_output().control_stiffness_n_per_m;
    let mut app = TherapistApp::new(cfg);
    app.show_samples(&samples, k);
    Harness::builder()
        .with_size(SIZE)
        .with_context_setup(theme::apply)
        .wgpu()
        .build_ui_state(|ui, app: &mut TherapistApp| app.ui(ui), app)
}

#[test]
fn snapshot_of_the_therapist_window() {
    let mut h = snapshot_console();
    h.run_steps(3);
    h.snapshot("therapist_window");
}

#[test]
fn snapshot_of_the_patient_window() {
    let scene = PatientScene {
        target_m: control_core::Vec2::new(0.35, 0.18),
        hand_m: control_core::Vec2::new(0.352, 0.172),
        force_n: control_core::Vec2::new(1.0, 3.0),
        centre_m: control_core::Vec2::new(0.35, 0.16),
        half_span_m: 0.07,
        show_force: true,
        state: PatientState::Running,
    };
    let mut h = Harness::builder().with_size([960.0, 720.0]).wgpu().build_ui(move |ui| patient_ui(ui, &scene));
    h.run_steps(2);
    h.snapshot("patient_window");
}

/// `tonus emulate` on a free loopback port with a 500 ms watchdog and `extra` arguments: the
/// process, its `listening` line and its address.
fn emulator(extra: &[&str]) -> (std::process::Child, serde_json::Value, std::net::SocketAddr) {
    use std::io::{BufRead, BufReader};
    let mut emu = std::process::Command::new(env!("CARGO_BIN_EXE_tonus"))
        .args(["emulate", "--listen", "127.0.0.1:0", "--watchdog-ms", "500"])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the emulator");
    let mut first = String::new();
    BufReader::new(emu.stdout.take().expect("stdout")).read_line(&mut first).expect("listening line");
    let v: serde_json::Value = serde_json::from_str(&first).expect("json");
    let addr = v["addr"].as_str().expect("addr").parse().expect("address");
    (emu, v, addr)
}

#[test]
fn a_session_over_the_device_link_against_the_emulator() {
    // `tonus emulate` in its own process; a generous watchdog (this machine stalls).
    let (mut emu, _, addr) = emulator(&[]);
    let mut cfg = GuiConfig::simulator();
    cfg.device = tonus_app::gui::DeviceChoice::Udp(addr);
    cfg.sessions_dir = temp_sessions("udp");
    let mut h = Harness::builder()
        .with_size(SIZE)
        .with_context_setup(theme::apply)
        .build_ui_state(|ui, app: &mut TherapistApp| app.ui(ui), TherapistApp::new(cfg));
    start(&mut h);
    step_until(&mut h, "frames over the link", |a| a.telemetry().is_some_and(|t| t.sample.t_secs > 0.3));
    h.state_mut().stop();
    let _ = emu.kill();
    let _ = emu.wait();
    let ended = h.state().ended().expect("ended").clone();
    assert!(ended.samples > 200, "{}", ended.samples);
    let session = tonus_app::disk::files::load_session(&ended.out).expect("recording");
    assert_eq!(session.header.device, format!("udp://{addr}"));
}

#[test]
fn an_assessment_on_the_robot_over_the_device_link() {
    let (mut emu, v, addr) = emulator(&["--hold", "0.35,0.16"]);
    let truth: Vec<f64> = v["hold_stiffness_n_per_m"]
        .as_array()
        .expect("the held stiffness")
        .iter()
        .flat_map(|r| r.as_array().expect("a row").iter().map(|x| x.as_f64().expect("a number")))
        .collect();
    let mut cfg = GuiConfig::simulator();
    cfg.device = tonus_app::gui::DeviceChoice::Udp(addr);
    cfg.sessions_dir = temp_sessions("assess-udp");
    let brief =
        r#"(name: "brief", blocks: [(stage: Passive, duration_secs: 0.8), (stage: Passive, duration_secs: 0.8)])"#;
    cfg.plan = Some(("brief.ron".into(), control_core::config::Plan::from_ron(brief).expect("plan")));
    let mut h = Harness::builder()
        .with_size(SIZE)
        .with_context_setup(theme::apply)
        .build_ui_state(|ui, app: &mut TherapistApp| app.ui(ui), TherapistApp::new(cfg));
    h.step();
    // A plan (`--plan`, chosen at start) runs over the device link too, and its end ends the
    // session; the assessment after it is not ended by that finished plan.
    assert_eq!(h.state().chosen_plan().map(|c| c.label.as_str()), Some("brief.ron"));
    start(&mut h);
    step_until(&mut h, "the plan's end", |a| !a.is_running());
    let ended = h.state().ended().expect("ended").clone();
    assert!(
        matches!(&ended.events.last().expect("events").kind, control_core::session::EventKind::Ended { reason } if reason == "plan finished"),
        "{:?}",
        ended.events
    );
    // Two rounds (some 11 s in real time) at the path's centre, the emulated patient's posture.
    h.state_mut().set_assess_rounds(2);
    h.state_mut().assess();
    assert!(h.state().is_running(), "{:?}", h.state().notice());
    let until = Instant::now() + Duration::from_secs(40);
    while h.state().is_running() {
        assert!(Instant::now() < until, "the assessment did not end");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = emu.kill();
    let _ = emu.wait();
    let a = h.state().assessment().expect("an assessment").clone();
    assert!(a.truth.is_none());
    let k = a.fit.stiffness_n_per_m;
    let scale = truth.iter().fold(0.0_f64, |m, t| m.max(t.abs()));
    for (e, t) in [k[(0, 0)], k[(0, 1)], k[(1, 0)], k[(1, 1)]].iter().zip(&truth) {
        assert!((e - t).abs() < 0.10 * scale, "K {k:?} against {truth:?}");
    }
    let session = tonus_app::disk::files::load_session(&a.file).expect("the assessment's session");
    assert_eq!(session.header.device, format!("udp://{addr}"));
    assert!(session.events.iter().any(|e| matches!(e.kind, control_core::session::EventKind::Assessment { .. })));
}

#[test]
fn a_saved_session_replays_with_play_pause_speed_and_scrubbing() {
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sessions/example-P-014.session");
    let mut h = console("replay");
    h.state_mut().open_replay(&example);
    h.step();
    let r = h.state().replay().expect("replay open");
    assert_eq!(r.session.samples.len(), 6000);
    assert!(r.markers.iter().any(|m| m.text.contains("active-assistive")), "{:?}", r.markers);
    // Playing at 2x: the data on screen advances (a step is a sixtieth of a second).
    h.state_mut().set_replay_speed(2.0);
    h.run_steps(30);
    let t_play = h.state().replay().expect("replay").t_secs;
    assert!(t_play > 0.5 && t_play < 5.9, "{t_play}");
    assert!(h.state().telemetry().is_some());
    h.get_by_label("Pause replay").click();
    h.run_steps(5);
    let paused_at = h.state().replay().expect("replay").t_secs;
    h.run_steps(10);
    assert!((h.state().replay().expect("replay").t_secs - paused_at).abs() < 1e-12, "paused");
    h.get_by_label("Play").click();
    h.run_steps(10);
    assert!(h.state().replay().expect("replay").t_secs > paused_at, "playing again");
    h.state_mut().toggle_replay();
    // Scrub back to 1 s: the views show the passive stage again.
    h.state_mut().seek(1.0);
    h.step();
    let t = h.state().telemetry().expect("state");
    assert!((t.sample.t_secs - 1.0).abs() < 0.002 && t.sample.stage == Stage::Passive, "{}", t.sample.t_secs);
    assert_eq!(h.state().segments().len(), 1);
    // Forward past the stage changes: three stages in the metrics.
    h.state_mut().seek(5.5);
    h.step();
    assert_eq!(h.state().segments().len(), 3);
    h.run_steps(2);
    h.get_by_label("Close replay").click();
    h.run_steps(2);
    assert!(h.state().replay().is_none());
}

#[test]
fn a_session_file_of_format_2_replays_too() {
    let old = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/format2-P-014.session");
    let mut h = console("replay-format-2");
    h.state_mut().open_replay(&old);
    h.step();
    let r = h.state().replay().expect("replay open");
    assert_eq!((r.session.header.format_version, r.session.samples.len()), (2, 6000));
    h.state_mut().seek(5.5);
    h.step();
    assert_eq!(h.state().segments().len(), 3);
}

#[test]
fn adaptive_damping_is_live_recorded_and_refused_when_infeasible() {
    let mut h = console("adaptive");
    start(&mut h);
    h.key_press(egui::Key::Num4);
    h.step();
    step_until(&mut h, "the loop in resistive", |a| a.telemetry().is_some_and(|t| t.sample.stage == Stage::Resistive));
    open_section(&mut h, "Adaptive damping");
    h.get_by_label("ζ = 1.0").scroll_to_me();
    h.run_steps(10);
    h.get_by_label("ζ = 1.0").click();
    h.run_steps(3);
    assert_eq!(h.state().protocol().adaptive_damping.law, Some(control_core::config::DampingLaw::Fixed { zeta: 1.0 }));
    // ζ = 0.65 with a patient whose own damping grows past 0.65 · 2√(3.5 kg · 300 N/m) =
    // 42.1 N·s/m would need a negative robot damping: the step to 43 is refused, 42 kept.
    h.get_by_label("ζ = 0.65").click();
    h.run_steps(3);
    h.get_by_label("increase Patient B_e").scroll_to_me();
    h.run_steps(5);
    for _ in 0..18 {
        h.get_by_label("increase Patient B_e").click();
        h.run_steps(2);
    }
    let a = h.state().protocol().adaptive_damping;
    assert!((a.human.damping_ns_per_m - 42.0).abs() < 1e-9, "{a:?}");
    assert!(matches!(h.state().notice(), Some(tonus_app::gui::Notice::Error(s)) if s.contains("infeasible")));
    // Seed 002's Table I: subject A, condition I, 85 cm, 20 N (the console's default query).
    h.get_by_label("Adaptive damping from seed 002's Table I").scroll_to_me();
    h.run_steps(5);
    h.get_by_label("Adaptive damping from seed 002's Table I").click();
    h.run_steps(3);
    let a = h.state().protocol().adaptive_damping;
    assert!(
        (a.human.mass_kg - 4.47).abs() < 1e-9
            && (a.human.damping_ns_per_m - 87.07).abs() < 1e-9
            && (a.human.stiffness_n_per_m - 1799.9).abs() < 1e-9,
        "{a:?}"
    );
    step_until(&mut h, "a second of resistive", |a| a.telemetry().is_some_and(|t| t.sample.t_secs > 1.5));
    h.get_by_label("Stop").scroll_to_me();
    h.run_steps(3);
    h.get_by_label("Stop").click();
    h.step();
    let ended = h.state().ended().expect("ended").clone();
    let session = tonus_app::disk::files::load_session(&ended.out).expect("recording");
    assert!(
        session.events.iter().any(|e| matches!(&e.kind,
            control_core::session::EventKind::ParameterEdit { name, value } if name == "adaptive_damping.law.zeta" && (*value - 1.0).abs() < 1e-12)),
        "{:?}",
        session.events
    );
    assert!(
        session.events.iter().any(|e| matches!(&e.kind,
            control_core::session::EventKind::ParameterEdit { name, value } if name == "adaptive_damping.human.damping_ns_per_m" && (*value - 42.0).abs() < 1e-12)),
        "{:?}",
        session.events
    );
}

/// A data folder with the patients `pseudonyms` and the plans `plans` (file name, RON).
fn data_folder(name: &str, pseudonyms: &[(&str, &str)], plans: &[(&str, &str)]) -> PathBuf {
    use tonus_app::disk::registry::{DataFolder, Patient};
    let dir = temp_sessions(name);
    let mut folder = DataFolder::open(&dir).expect("data folder");
    for (p, notes) in pseudonyms {
        let p = Patient { pseudonym: (*p).into(), affected_side: None, notes: (*notes).into(), created_unix_secs: 0 };
        folder.add_patient(&p).expect("patient");
    }
    for (file, text) in plans {
        std::fs::write(dir.join("plans").join(file), text).expect("plan");
    }
    dir
}

fn console_on(dir: &std::path::Path, pseudonym: &str) -> Harness<'static, TherapistApp> {
    let mut cfg = GuiConfig::simulator();
    cfg.pseudonym = pseudonym.into();
    cfg.sessions_dir = dir.join("sessions");
    cfg.data_dir = Some(dir.to_owned());
    console_with(cfg)
}

/// Replaces the text of the field labelled `label` with `text`.
fn retype(h: &mut Harness<'_, TherapistApp>, label: &str, text: &str) {
    h.get_by_label(label).focus();
    h.run_steps(1);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.key_press(egui::Key::Backspace);
    h.run_steps(1);
    h.get_by_label(label).type_text(text);
    h.run_steps(1);
}

#[test]
fn the_patient_picker_searches_adds_and_chooses() {
    let dir = data_folder("picker", &[("P-alpha", "left hemiparesis"), ("P-beta", "")], &[]);
    let mut h = console_on(&dir, "");
    h.run_steps(3);
    h.get_by_label("Choose the patient");
    // No session and no assessment before a patient is chosen.
    h.state_mut().start();
    assert!(!h.state().is_running());
    assert!(format!("{:?}", h.state().notice()).contains("choose the patient first"), "{:?}", h.state().notice());
    // Search by pseudonym or notes, any case.
    retype(&mut h, "search", "BETA");
    h.run_steps(2);
    assert!(h.query_by_label_contains("P-alpha").is_none());
    h.get_by_label_contains("P-beta");
    retype(&mut h, "search", "hemi");
    h.run_steps(3);
    h.get_by_label_contains("P-alpha");
    assert!(h.query_by_label_contains("P-beta").is_none());
    // Refused additions say why and choose nobody.
    h.get_by_label("Add patient").click();
    h.run_steps(3);
    assert!(h.state().folder().and_then(|f| f.error()).is_some_and(|e| e.contains("must not be empty")));
    retype(&mut h, "pseudonym", "P-beta");
    h.get_by_label("Add patient").click();
    h.run_steps(3);
    let e = h.state().folder().and_then(|f| f.error()).unwrap_or_default().to_owned();
    assert!(e.contains("P-beta") && e.contains("already"), "{e}");
    assert_eq!(h.state().folder().and_then(|f| f.chosen()), None);
    // A new patient is added to the folder and chosen.
    retype(&mut h, "pseudonym", "P-gamma");
    h.get_by_label("Add patient").click();
    h.run_steps(3);
    assert_eq!(h.state().folder().and_then(|f| f.chosen()), Some("P-gamma"));
    assert!(h.query_by_label("Choose the patient").is_none(), "the picker closed");
    let folder = tonus_app::disk::registry::DataFolder::open(&dir).expect("open");
    assert!(folder.known_patient("P-gamma").is_ok());
    // Changed by hand from the header, to a listed one.
    h.get_by_label("Change patient…").click();
    h.run_steps(3);
    h.get_by_label_contains("P-alpha").click();
    h.run_steps(3);
    assert_eq!(h.state().folder().and_then(|f| f.chosen()), Some("P-alpha"));
    start(&mut h);
    h.get_by_label("Stop").click();
    h.step();
    let ended = h.state().ended().expect("ended").clone();
    let session = tonus_app::disk::files::load_session(&ended.out).expect("recording");
    assert_eq!(session.header.patient_pseudonym, "P-alpha");
}

/// A plan of four blocks: passive 1.5 s, active-assistive 3 s with a rule, active 600 s,
/// passive 5 s.
const SHORT_PLAN: &str = r#"(name: "short", blocks: [
    (stage: Passive, duration_secs: 1.5),
    (stage: ActiveAssistive, duration_secs: 3, dead_band_n: Some(2.5),
     progression: Some((target_error_m: 0.002, consecutive: 2, step_factor: 0.8, min_dead_band_n: 0.2, max_dead_band_n: 12))),
    (stage: Active, duration_secs: 600),
    (stage: Passive, duration_secs: 5),
])"#;

fn notes(events: &[control_core::session::Event]) -> Vec<String> {
    events
        .iter()
        .filter_map(|e| match &e.kind {
            control_core::session::EventKind::Note { text } => Some(text.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_plan_runs_block_by_block_with_pause_skip_extend_and_take_over() {
    use control_core::session::plan::PlanState;
    let dir = data_folder(
        "plan-run",
        &[("P-000", ""), ("P-001", "")],
        &[("short.ron", SHORT_PLAN), ("broken.ron", "(name: ")],
    );
    // P-001's own plan is offered to P-001 only.
    let own = dir.join("own.ron");
    std::fs::write(&own, r#"(name: "own", blocks: [(stage: Active, duration_secs: 60)])"#).expect("write");
    let mut folder = tonus_app::disk::registry::DataFolder::open(&dir).expect("open");
    folder.add_plan(&own, Some("P-001")).expect("P-001's plan");
    let mut h = console_on(&dir, "P-001");
    h.run_steps(3);
    assert!(h.state().plans().iter().any(|c| c.label == "P-001: own.ron"), "{:?}", h.state().plans());
    h.get_by_label("Change patient…").click();
    h.run_steps(3);
    h.get_by_label_contains("P-000").click();
    h.run_steps(3);
    let labels: Vec<String> = h.state().plans().iter().map(|c| c.label.clone()).collect();
    assert_eq!(labels.len(), 3, "{labels:?}");
    assert!(labels[0].starts_with("shipped: "));
    let broken = labels.iter().position(|l| l == "broken.ron").expect("broken listed");
    assert!(h.state().plans()[broken].plan.is_err());
    // A plan that cannot be read is refused at start, naming it.
    h.state_mut().choose_plan(Some(broken));
    h.state_mut().start();
    assert!(!h.state().is_running());
    assert!(format!("{:?}", h.state().notice()).contains("broken.ron"), "{:?}", h.state().notice());
    let short = labels.iter().position(|l| l == "short.ron").expect("short listed");
    h.state_mut().choose_plan(Some(short));
    h.run_steps(3);
    h.get_by_label_contains("4 blocks");
    start(&mut h);
    assert_eq!(h.state().stage(), Stage::Passive);
    step_until(&mut h, "block 1", |a| a.plan_position().is_some_and(|p| p.block == 1));
    h.run_steps(2);
    h.get_by_label_contains("block 1 of 4");
    // Block 2 comes by itself, with its stage (bumpless) and its dead band.
    step_until(&mut h, "block 2", |a| a.plan_position().is_some_and(|p| p.block == 2));
    assert_eq!(h.state().stage(), Stage::ActiveAssistive);
    assert!((h.state().protocol().command.dead_band_n - 2.5).abs() < 1e-9);
    // Skip: block 3 at once.
    h.get_by_label("Skip block").click();
    h.run_steps(2);
    let p = h.state().plan_position().expect("position");
    assert_eq!((p.block, p.stage), (3, Stage::Active));
    assert!(p.block_left_secs > 590.0, "{p:?}");
    // Extend by a minute.
    h.get_by_label("+1 min").click();
    h.run_steps(2);
    assert!(h.state().plan_position().expect("position").block_left_secs > 650.0);
    h.get_by_label_contains("block 3 of 4, 1");
    // Paused, the plan clock holds.
    h.state_mut().toggle_pause();
    step_until(&mut h, "paused telemetry", |a| a.telemetry().is_some_and(|t| t.paused));
    h.run_steps(2);
    let held = h.state().plan_position().expect("position").block_left_secs;
    for _ in 0..20 {
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(h.state().telemetry().is_some_and(|t| t.paused));
    assert!((h.state().plan_position().expect("position").block_left_secs - held).abs() < 1e-9);
    h.state_mut().toggle_pause();
    step_until(&mut h, "resumed telemetry", |a| a.telemetry().is_some_and(|t| !t.paused));
    // Taken over: the plan stops acting; a stage by hand is the therapist's.
    h.get_by_label("Take over").click();
    h.run_steps(2);
    assert_eq!(h.state().plan_state(), Some(PlanState::TakenOver));
    h.get_by_label_contains("taken over");
    h.state_mut().select_stage(Stage::Passive);
    step_until(&mut h, "the passive stage", |a| a.telemetry().is_some_and(|t| t.sample.stage == Stage::Passive));
    h.get_by_label("Stop").click();
    h.step();
    let ended = h.state().ended().expect("ended").clone();
    let session = tonus_app::disk::files::load_session(&ended.out).expect("recording");
    let n = notes(&session.events);
    for part in [
        "plan \"short\" block 1/4: passive",
        "plan \"short\" block 2/4: active-assistive",
        "plan \"short\" block 2/4 skipped by the therapist",
        "plan \"short\" block 3/4: active",
        "plan \"short\" block 3/4 extended by the therapist by 60 s",
        "paused",
        "resumed",
        "plan \"short\" taken over by hand in block 3/4",
    ] {
        assert!(n.iter().any(|t| t.starts_with(part)), "{part}: {n:?}");
    }
    assert!(!n.iter().any(|t| t.contains("block 4/4")), "{n:?}");
    let stages: Vec<Stage> = session
        .events
        .iter()
        .filter_map(|e| match e.kind {
            control_core::session::EventKind::StageChange { to, .. } => Some(to),
            _ => None,
        })
        .collect();
    assert_eq!(stages, [Stage::ActiveAssistive, Stage::Active, Stage::Passive], "{:?}", session.events);
    // The next session of the plan starts block 2 where this one left it.
    let plan = control_core::config::Plan::from_ron(SHORT_PLAN).expect("plan");
    let levels = control_core::session::plan::levels_from(&plan, &session.events).expect("the plan ran");
    // (No movement of seed 000's slow target ends within the block's second: no step.)
    assert!(levels[1].is_some_and(|l| (l - 2.5).abs() < 1e-9), "{levels:?}");
    assert_eq!(levels[2], None, "a block without a rule has no level");
}

#[test]
fn a_plan_that_runs_out_ends_and_saves_the_session() {
    let plan =
        r#"(name: "brief", blocks: [(stage: Passive, duration_secs: 0.8), (stage: Active, duration_secs: 0.8)])"#;
    let dir = data_folder("plan-end", &[("P-000", "")], &[("brief.ron", plan)]);
    let mut h = console_on(&dir, "P-000");
    let i = h.state().plans().iter().position(|c| c.label == "brief.ron").expect("listed");
    h.state_mut().choose_plan(Some(i));
    start(&mut h);
    step_until(&mut h, "the plan's end", |a| !a.is_running());
    let ended = h.state().ended().expect("ended").clone();
    let session = tonus_app::disk::files::load_session(&ended.out).expect("recording");
    let last = session.events.last().expect("events");
    assert!(
        matches!(&last.kind, control_core::session::EventKind::Ended { reason } if reason == "plan finished"),
        "{last:?}"
    );
    // Not before the plan's length: its clock is the samples' time, not the frames'.
    let finished = session
        .events
        .iter()
        .find(
            |e| matches!(&e.kind, control_core::session::EventKind::Note { text } if text == "plan \"brief\" finished"),
        )
        .expect("the plan's end noted");
    assert!(finished.t_secs >= 1.6 - 1e-9, "{finished:?}");
}

#[test]
fn the_progress_view_shows_the_patients_sessions() {
    let dir = data_folder("progress-view", &[("P-000", "")], &[]);
    let d = dir.to_str().expect("path");
    for seed in ["1", "2"] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_tonus"))
            .args([
                "simulate",
                "--stage",
                "active-assistive",
                "--duration",
                "30",
                "--omega",
                "0.6",
                "--fast",
                "--seed",
                seed,
            ])
            .args(["--patient", "healthy"])
            .args(["--data", d, "--pseudonym", "P-000"])
            .output()
            .expect("tonus simulate");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let mut h = console_on(&dir, "P-000");
    h.run_steps(3);
    h.get_by_label("Progress").click();
    h.run_steps(5);
    h.get_by_label_contains("Progress — P-000");
    h.get_by_label_contains("2 sessions");
    let p = h.state().folder().and_then(|f| f.progress()).expect("progress");
    assert_eq!(p.sessions.len(), 2);
    assert!(p.trend.contains_key("active-assistive"));
    h.get_by_label_contains("mean |error along the movement|");
    // A session recorded here is added to the open view once it is registered.
    start(&mut h);
    step_until(&mut h, "half a second", |a| a.telemetry().is_some_and(|t| t.sample.t_secs > 0.5));
    h.get_by_label("Stop").click();
    h.step();
    step_until(&mut h, "the registration", |a| {
        a.folder().and_then(|f| f.progress()).is_some_and(|p| p.sessions.len() == 3)
    });
}

#[test]
fn the_metrics_panel_shows_the_movements_clinical_metrics() {
    // 30 s of active-assistive with a target of 0.6 rad/s: whole half-cycles of 5.2 s.
    let dir = temp_sessions("movements");
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("m.session");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tonus"))
        .args(["simulate", "--stage", "active-assistive", "--duration", "30", "--omega", "0.6", "--fast"])
        .args(["--patient", "healthy", "--out", file.to_str().expect("path")])
        .output()
        .expect("tonus simulate");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let session = tonus_app::disk::files::load_session(&file).expect("session");
    let all = control_core::session::movement::movement_metrics(
        &session.samples,
        session.header.protocol.trajectory.movement_dir(),
        session.header.dt_secs,
    );
    assert!(all.len() >= 4, "{all:?}");
    let mut h = console("movements-console");
    h.state_mut().open_replay(&file);
    h.step();
    h.state_mut().toggle_replay();
    // Halfway: the movements that ended by then, scored as the recording scores them.
    h.state_mut().seek(15.0);
    h.run_steps(2);
    let shown = h.state().movement_metrics();
    assert!(!shown.is_empty() && shown.len() < all.len(), "{} of {}", shown.len(), all.len());
    assert_eq!(shown, all[..shown.len()]);
    h.get_by_label("Movements, per stage");
    let sparc = control_core::session::movement::summary(&shown, Stage::ActiveAssistive).sparc_mean.expect("SPARC");
    h.get_by_label(&format!("{sparc:.2}"));
}

//! The window's UI functions. Each reads the data and the view state and pushes
//! [`Command`]s; none changes anything itself.

use cams_core::sequence::{ManipulationSequence, SUMMARY_METRICS};
use eframe::egui::{self, Align2, Color32, FontId, Key, PointerButton, Pos2, Rect, Sense, Stroke, Vec2};
use egui_plot::{Line, Plot, PlotPoints, VLine};

use super::{Command, OpenFile};
use crate::scene::Overlay;
use crate::state::{Layout, SPEED_RANGE, Timeline, ViewCommand, ViewState};

/// The keyboard shortcuts, as the help panel lists them.
const SHORTCUTS: [(&str, &str); 11] = [
    ("Space", "play / pause"),
    ("Left / Right", "previous / next frame"),
    ("Shift + Left / Right", "10 frames back / forward"),
    ("Home / End", "first / last frame"),
    ("Up / Down", "faster / slower"),
    ("L", "loop on / off"),
    ("R", "reset the view"),
    ("Tab", "next file"),
    ("H or F1", "this help"),
    ("Drag / right-drag / scroll", "orbit / pan / zoom"),
    ("Drop .glb files", "open them"),
];

fn view(c: ViewCommand) -> Command {
    Command::View(c)
}

/// Keyboard shortcuts and dropped files.
pub(super) fn input_commands(ctx: &egui::Context, state: &ViewState, files: usize) -> Vec<Command> {
    let mut out: Vec<Command> = ctx.input(|i| {
        i.raw
            .dropped_files
            .iter()
            .map(|f| Command::Open(f.path().to_path_buf()))
            .collect()
    });
    if ctx.egui_wants_keyboard_input() {
        return out;
    }
    ctx.input(|i| {
        let step = if i.modifiers.shift { 10 } else { 1 };
        let keys = [
            (Key::Space, ViewCommand::TogglePlay),
            (Key::ArrowLeft, ViewCommand::Step(-step)),
            (Key::ArrowRight, ViewCommand::Step(step)),
            (Key::Home, ViewCommand::First),
            (Key::End, ViewCommand::Last),
            (Key::ArrowUp, ViewCommand::SetSpeed(state.speed * 1.25)),
            (Key::ArrowDown, ViewCommand::SetSpeed(state.speed / 1.25)),
            (Key::L, ViewCommand::SetLoop(!state.looping)),
            (Key::R, ViewCommand::ResetView),
            (Key::Tab, ViewCommand::Select((state.selected + 1) % files.max(1))),
            (Key::H, ViewCommand::ToggleHelp),
            (Key::F1, ViewCommand::ToggleHelp),
        ];
        for (key, command) in keys {
            if i.key_pressed(key) {
                out.push(view(command));
            }
        }
    });
    out
}

/// The file tabs, the layout switch, the open field, the help button and messages.
pub(super) fn top_bar_ui(
    ui: &mut egui::Ui,
    files: &[OpenFile],
    state: &ViewState,
    messages: &[String],
    out: &mut Vec<Command>,
) {
    egui::Panel::top("files").show(ui, |ui| {
        ui.horizontal_wrapped(|ui| {
            for (i, file) in files.iter().enumerate() {
                if ui.selectable_label(i == state.selected, file.name()).clicked() {
                    out.push(view(ViewCommand::Select(i)));
                }
                if ui.small_button("x").on_hover_text("close").clicked() {
                    out.push(Command::Close(i));
                }
                ui.separator();
            }
            if files.len() > 1 {
                let side = state.layout == Layout::SideBySide;
                if ui.selectable_label(side, "side by side").clicked() {
                    out.push(view(ViewCommand::SetLayout(if side {
                        Layout::Single
                    } else {
                        Layout::SideBySide
                    })));
                }
            }
            let id = egui::Id::unique("open path");
            let mut path: String = ui.data_mut(|d| d.get_temp(id).unwrap_or_default());
            let field = ui.add(
                egui::TextEdit::singleline(&mut path)
                    .hint_text("path/to/result.glb")
                    .desired_width(220.0),
            );
            let enter = field.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
            if (ui.button("Open").clicked() || enter) && !path.trim().is_empty() {
                out.push(Command::Open(path.trim().into()));
                path.clear();
            }
            ui.data_mut(|d| d.insert_temp(id, path));
            if ui.button("Help").clicked() {
                out.push(view(ViewCommand::ToggleHelp));
            }
        });
        for (i, message) in messages.iter().enumerate() {
            ui.horizontal(|ui| {
                ui.colored_label(Color32::from_rgb(200, 30, 30), message);
                if ui.small_button("dismiss").clicked() {
                    out.push(Command::Dismiss(i));
                }
            });
        }
    });
}

/// The window without files.
pub(super) fn empty_ui(ui: &mut egui::Ui) {
    egui::CentralPanel::default().show(ui, |ui| {
        ui.centered_and_justified(|ui| {
            ui.heading("Drop a cams sequence (.glb) here, or type its path above and press Open.");
        });
    });
}

/// Play controls, speed, loop, and the scrub bar with the stages marked.
pub(super) fn timeline_ui(
    ui: &mut egui::Ui,
    seq: &ManipulationSequence,
    state: &ViewState,
    timeline: &Timeline,
    out: &mut Vec<Command>,
) {
    egui::Panel::bottom("timeline").show(ui, |ui| {
        ui.add_space(4.0);
        ui.horizontal(|ui| {
            let buttons = [
                ("|<", "first frame (Home)", ViewCommand::First),
                ("<", "previous frame (Left)", ViewCommand::Step(-1)),
                (
                    if state.playing { "pause" } else { "play" },
                    "Space",
                    ViewCommand::TogglePlay,
                ),
                (">", "next frame (Right)", ViewCommand::Step(1)),
                (">|", "last frame (End)", ViewCommand::Last),
            ];
            for (label, hint, command) in buttons {
                if ui.button(label).on_hover_text(hint).clicked() {
                    out.push(view(command));
                }
            }
            let mut looping = state.looping;
            if ui.checkbox(&mut looping, "loop").changed() {
                out.push(view(ViewCommand::SetLoop(looping)));
            }
            let mut speed = state.speed;
            let slider = egui::Slider::new(&mut speed, SPEED_RANGE[0]..=SPEED_RANGE[1])
                .logarithmic(true)
                .text("speed");
            if ui.add(slider).changed() {
                out.push(view(ViewCommand::SetSpeed(speed)));
            }
            let frame = state.frame().min(seq.num_frames() - 1);
            ui.monospace(format!(
                "frame {frame:>4} / {}  {:6.2} s  {}",
                timeline.frames - 1,
                frame as f64 / seq.fps,
                stage_at(seq, frame).unwrap_or("")
            ));
        });
        scrub_bar(ui, seq, state.frame(), timeline.frames, out);
        ui.add_space(4.0);
    });
}

/// The name of the stage a frame is in.
fn stage_at(seq: &ManipulationSequence, frame: usize) -> Option<&str> {
    let i = seq.stage_end_frames.iter().position(|end| frame <= *end)?;
    Some(&seq.stage_names[i])
}

/// A bar across the window: stages as alternating bands with their names, boundaries
/// as ticks, the playhead as a line; click or drag to go to a frame.
fn scrub_bar(ui: &mut egui::Ui, seq: &ManipulationSequence, frame: usize, frames: usize, out: &mut Vec<Command>) {
    let (rect, response) = ui.allocate_exact_size(Vec2::new(ui.available_width(), 26.0), Sense::click_and_drag());
    let last = frames.saturating_sub(1).max(1) as f32;
    let x_of = |f: f32| rect.left() + rect.width() * (f / last).clamp(0.0, 1.0);
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 3.0, Color32::from_gray(60));
    let mut start = 0.0;
    for (i, (name, end)) in seq.stage_names.iter().zip(&seq.stage_end_frames).enumerate() {
        let band = Rect::from_x_y_ranges(x_of(start)..=x_of(*end as f32), rect.y_range());
        let fill = if i % 2 == 0 {
            Color32::from_rgb(70, 90, 120)
        } else {
            Color32::from_rgb(90, 110, 140)
        };
        painter.rect_filled(band.shrink2(Vec2::new(0.0, 2.0)), 2.0, fill);
        painter.text(
            band.left_center() + Vec2::new(4.0, 0.0),
            Align2::LEFT_CENTER,
            name,
            FontId::proportional(12.0),
            Color32::WHITE,
        );
        painter.vline(
            x_of(*end as f32),
            rect.y_range(),
            Stroke::new(2.0, Color32::from_rgb(255, 200, 80)),
        );
        start = *end as f32;
    }
    painter.vline(
        x_of(frame as f32),
        rect.y_range(),
        Stroke::new(3.0, Color32::from_rgb(255, 80, 80)),
    );
    if (response.clicked() || response.dragged())
        && let Some(p) = response.interact_pointer_pos()
    {
        let f = ((p.x - rect.left()) / rect.width().max(1.0) * last).round().max(0.0) as usize;
        out.push(view(ViewCommand::SetFrame(f)));
    }
}

/// The file's facts, the overlay toggles, the per-frame plots and the metrics.
pub(super) fn side_panel_ui(ui: &mut egui::Ui, file: &OpenFile, state: &ViewState, out: &mut Vec<Command>) {
    let seq = file.inputs.sequence();
    egui::Panel::right("details").default_size(320.0).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.heading(file.name());
            egui::Grid::new("facts").num_columns(2).show(ui, |ui| {
                let rows = [
                    ("file", file.path.display().to_string()),
                    ("category", seq.category.map_or("(none)", |c| c.name()).to_string()),
                    ("fps", format!("{}", seq.fps)),
                    (
                        "frames",
                        // The clip's length: from frame 0's time to the last frame's, as glTF players see it.
                        format!(
                            "{} ({:.2} s)",
                            seq.num_frames(),
                            seq.num_frames().saturating_sub(1) as f64 / seq.fps
                        ),
                    ),
                    ("hand", format!("{:?}", seq.hand.kind)),
                    (
                        "parts",
                        seq.object
                            .parts
                            .iter()
                            .map(|p| p.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    ),
                ];
                for (k, v) in rows {
                    ui.strong(k);
                    ui.label(v);
                    ui.end_row();
                }
                ui.strong("stages");
                let mut start = 0;
                let stages: Vec<String> = seq
                    .stage_names
                    .iter()
                    .zip(&seq.stage_end_frames)
                    .map(|(n, end)| {
                        let s = format!("{n}: frames {start}-{end}");
                        start = end + 1;
                        s
                    })
                    .collect();
                ui.label(stages.join("\n"));
                ui.end_row();
            });

            ui.separator();
            ui.strong("Overlays");
            for overlay in Overlay::ALL {
                let mut on = state.overlays.get(overlay);
                if ui.checkbox(&mut on, overlay.label()).changed() {
                    out.push(view(ViewCommand::SetOverlay(overlay, on)));
                }
                if overlay == Overlay::PlanContacts && file.inputs.plan_contacts().is_none() {
                    ui.weak("   this file carries no CAMS plan: nothing to show");
                }
            }

            ui.separator();
            ui.strong("Metrics");
            if seq.summary_metrics.is_empty() {
                ui.weak("none stored in the file (cams eval scores it)");
            }
            // In SUMMARY_METRICS order, then any others by name.
            let mut metrics: Vec<_> = seq.summary_metrics.iter().collect();
            metrics.sort_by_key(|(name, _)| {
                (
                    SUMMARY_METRICS.iter().position(|m| m == name).unwrap_or(usize::MAX),
                    *name,
                )
            });
            for (name, value) in metrics {
                ui.label(format!("{}: {value:.4}", metric_label(name)));
            }

            ui.separator();
            let frame = state.frame().min(seq.num_frames() - 1);
            let series = &file.series;
            let as_f64 = |v: &[usize]| v.iter().map(|x| *x as f64).collect::<Vec<_>>();
            plot(ui, "deepest penetration (mm)", &series.max_penetration_mm, frame, out);
            plot(
                ui,
                "hand vertices in contact",
                &as_f64(&series.contact_vertices),
                frame,
                out,
            );
            plot(
                ui,
                "hand vertices inside",
                &as_f64(&series.penetrating_vertices),
                frame,
                out,
            );
            for (name, unit, values) in &series.joint_values {
                plot(ui, &format!("joint `{name}` ({unit})"), values, frame, out);
            }
            // Series the file carries (e.g. from an evaluation).
            for (name, values) in &seq.frame_metrics {
                plot(ui, &format!("{name} (stored)"), values, frame, out);
            }
        });
    });
}

/// The paper's names for the summary metrics cams stores.
fn metric_label(name: &str) -> String {
    match name {
        "penetration_percent" => "Pen (%)".into(),
        "contact_movement" => "Mov".into(),
        "articulation" => "Art".into(),
        "max_penetration_m" => "deepest penetration (m)".into(),
        "table_penetration_percent" => "below the table (%)".into(),
        "max_table_depth_m" => "deepest below the table (m)".into(),
        other => other.into(),
    }
}

/// A per-frame plot with the current frame marked; a click goes to the clicked frame.
fn plot(ui: &mut egui::Ui, title: &str, values: &[f64], frame: usize, out: &mut Vec<Command>) {
    ui.label(title);
    let points: PlotPoints<'_> = values.iter().enumerate().map(|(i, v)| [i as f64, *v]).collect();
    let response = Plot::new(title)
        .height(80.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .include_y(0.0)
        .show(ui, |p| {
            p.line(Line::new(title, points).color(Color32::from_rgb(90, 160, 255)));
            p.vline(VLine::new("frame", frame as f64).color(Color32::from_rgb(255, 80, 80)));
            p.pointer_coordinate()
        });
    if response.response.clicked()
        && let Some(at) = response.inner
    {
        out.push(view(ViewCommand::SetFrame(at.x.round().max(0.0) as usize)));
    }
}

/// A name over each column of the 3D views, and the camera's pointer controls.
pub(super) fn viewport_ui(
    ui: &mut egui::Ui,
    rect: Rect,
    columns: &[(String, [u32; 4])],
    pixels_per_point: f32,
    out: &mut Vec<Command>,
) {
    let response = ui.allocate_rect(rect, Sense::click_and_drag());
    if columns.len() > 1 {
        let painter = ui.painter_at(rect);
        for (name, [x, y, ..]) in columns {
            let at = Pos2::new(*x as f32, *y as f32) / pixels_per_point + Vec2::new(8.0, 6.0);
            painter.text(at, Align2::LEFT_TOP, name, FontId::proportional(14.0), Color32::BLACK);
        }
    }
    let height = rect.height();
    let delta = response.drag_delta();
    if response.dragged_by(PointerButton::Primary) && !ui.input(|i| i.modifiers.shift) {
        out.push(view(ViewCommand::Orbit {
            dx: delta.x,
            dy: delta.y,
            height,
        }));
    } else if response.dragged_by(PointerButton::Secondary)
        || response.dragged_by(PointerButton::Middle)
        || response.dragged_by(PointerButton::Primary)
    {
        out.push(view(ViewCommand::Pan {
            dx: delta.x,
            dy: delta.y,
            height,
        }));
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            out.push(view(ViewCommand::Zoom((scroll * 0.002).exp())));
        }
    }
    if response.double_clicked() {
        out.push(view(ViewCommand::ResetView));
    }
}

/// The keyboard help.
pub(super) fn help_ui(ctx: &egui::Context, state: &ViewState, out: &mut Vec<Command>) {
    let mut open = state.show_help;
    egui::Window::new("Keyboard and mouse")
        .open(&mut open)
        .collapsible(false)
        .resizable(false)
        .show(ctx, |ui| {
            egui::Grid::new("shortcuts").num_columns(2).show(ui, |ui| {
                for (keys, what) in SHORTCUTS {
                    ui.monospace(keys);
                    ui.label(what);
                    ui.end_row();
                }
            });
        });
    if open != state.show_help {
        out.push(view(ViewCommand::ToggleHelp));
    }
}

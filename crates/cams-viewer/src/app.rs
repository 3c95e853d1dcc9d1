//! The window: eframe with wgpu. The app owns the data (open files), the [`ViewState`]
//! and the GPU objects; the `*_ui` functions in [`ui`] read them and emit [`Command`]s,
//! which [`ViewerApp::apply`] carries out in one place after each frame's UI.

mod ui;

use std::path::{Path, PathBuf};

use cams_core::hand::HandModel;

use crate::ViewerError;
use crate::camera::Camera;
use crate::headless::side_by_side;
use crate::render::{RenderTarget, Renderer, View, samples_for};
use crate::scene::{FrameSeries, Overlays, Scene, SceneInputs, scene};
use crate::state::{Layout, Timeline, ViewCommand, ViewState};

/// How the window starts.
pub struct WindowOptions {
    /// Files to open (a file that cannot be read shows a message in the window).
    pub files: Vec<PathBuf>,
    /// The hand model the sequences are posed on.
    pub hand_model: HandModel,
    /// The overlays shown at first.
    pub overlays: Overlays,
    /// Opens paused on this frame; without it the window plays from frame 0.
    pub start_frame: Option<usize>,
    /// Closes the window after this many drawn frames (for smoke tests).
    pub quit_after_frames: Option<u64>,
}

/// What happened in a window session.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WindowReport {
    /// Frames drawn.
    pub frames_drawn: u64,
    /// Wall time spent playing, seconds.
    pub played_secs: f64,
    /// The frame shown last.
    pub last_frame: usize,
    /// Files open at the end.
    pub files_open: usize,
    /// Messages shown (load errors), oldest first.
    pub messages: Vec<String>,
}

/// Opens the viewer window and returns when it closes. Needs a display (X11).
pub fn run_window(options: WindowOptions) -> Result<WindowReport, ViewerError> {
    let mut report = WindowReport::default();
    let native = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title("cams view")
            .with_inner_size([1280.0, 800.0])
            .with_drag_and_drop(true),
        ..Default::default()
    };
    let result = eframe::run_native(
        "cams view",
        native,
        Box::new(|_cc| Ok(Box::new(ViewerApp::new(options, &mut report)))),
    );
    result.map_err(|e| ViewerError::Window(e.to_string()))?;
    Ok(report)
}

/// One open sequence.
struct OpenFile {
    path: PathBuf,
    inputs: SceneInputs,
    series: FrameSeries,
    home: Camera,
    /// The last scene built, with the frame and overlays it was built for (replaying
    /// a paused frame or orbiting does not rebuild it).
    cached: Option<(usize, Overlays, Scene)>,
}

impl OpenFile {
    fn load(path: &Path, model: &HandModel) -> Result<Self, String> {
        let sequence = cams_io::read_sequence_glb(path).map_err(|e| e.to_string())?;
        let inputs = SceneInputs::new(sequence, model).map_err(|e| format!("{}: {e}", path.display()))?;
        let (lo, hi) = inputs.object_bounds();
        Ok(Self {
            path: path.to_path_buf(),
            series: inputs.frame_series(),
            home: Camera::framing(lo, hi),
            inputs,
            cached: None,
        })
    }

    fn scene(&mut self, frame: usize, overlays: &Overlays) -> &Scene {
        let frame = frame.min(self.inputs.sequence().num_frames() - 1);
        if !matches!(&self.cached, Some((f, o, _)) if *f == frame && o == overlays) {
            self.cached = Some((frame, *overlays, scene(&self.inputs, frame, overlays)));
        }
        &self.cached.as_ref().expect("just built").2
    }

    fn name(&self) -> String {
        self.path
            .file_name()
            .map_or_else(|| self.path.display().to_string(), |n| n.to_string_lossy().into_owned())
    }
}

/// What the UI asks for.
#[derive(Clone, Debug, PartialEq)]
enum Command {
    /// A change of the view state.
    View(ViewCommand),
    /// Open a file.
    Open(PathBuf),
    /// Close the file with this index.
    Close(usize),
    /// Remove the message with this index.
    Dismiss(usize),
}

/// The GPU side: the renderer, its target, and the target registered as an egui texture.
struct Gpu {
    renderer: Renderer,
    target: RenderTarget,
    texture: eframe::egui::TextureId,
}

struct ViewerApp<'a> {
    files: Vec<OpenFile>,
    state: ViewState,
    messages: Vec<String>,
    hand_model: HandModel,
    gpu: Option<Gpu>,
    quit_after_frames: Option<u64>,
    report: &'a mut WindowReport,
}

impl<'a> ViewerApp<'a> {
    fn new(options: WindowOptions, report: &'a mut WindowReport) -> Self {
        let mut app = Self {
            files: Vec::new(),
            state: ViewState::new(
                Camera::framing(glam::Vec3::splat(-0.2), glam::Vec3::splat(0.2)),
                options.overlays,
            ),
            messages: Vec::new(),
            hand_model: options.hand_model,
            gpu: None,
            quit_after_frames: options.quit_after_frames,
            report,
        };
        for path in options.files {
            app.apply(Command::Open(path));
        }
        match options.start_frame {
            Some(frame) => app.apply(Command::View(ViewCommand::SetFrame(frame))),
            // A motion is judged by watching it: start playing.
            None if !app.files.is_empty() => app.apply(Command::View(ViewCommand::TogglePlay)),
            None => {}
        }
        app
    }

    /// The timeline the view commands act on: the shown files' longest sequence.
    fn timeline(&self) -> Timeline {
        let selected = self.files.get(self.state.selected);
        let frames = match self.state.layout {
            Layout::Single => selected.map_or(1, |f| f.inputs.sequence().num_frames()),
            Layout::SideBySide => self
                .files
                .iter()
                .map(|f| f.inputs.sequence().num_frames())
                .max()
                .unwrap_or(1),
        };
        Timeline {
            frames,
            fps: selected.map_or(30.0, |f| f.inputs.sequence().fps),
            files: self.files.len(),
            home: selected.map_or(self.state.camera, |f| f.home),
        }
    }

    /// The one place where commands change the app.
    fn apply(&mut self, command: Command) {
        match command {
            Command::View(c) => {
                if let ViewCommand::Advance(dt) = c
                    && self.state.playing
                {
                    self.report.played_secs += dt;
                }
                let timeline = self.timeline();
                self.state.apply(c, &timeline);
            }
            Command::Open(path) => match OpenFile::load(&path, &self.hand_model) {
                Ok(file) => {
                    let first = self.files.is_empty();
                    self.files.push(file);
                    let timeline = self.timeline();
                    self.state.apply(ViewCommand::Select(self.files.len() - 1), &timeline);
                    if first {
                        let timeline = self.timeline();
                        self.state.apply(ViewCommand::ResetView, &timeline);
                    }
                }
                Err(message) => self.messages.push(message),
            },
            Command::Close(i) => {
                if i < self.files.len() {
                    self.files.remove(i);
                    let selected = self.state.selected.min(self.files.len().saturating_sub(1));
                    let timeline = self.timeline();
                    self.state.apply(ViewCommand::Select(selected), &timeline);
                    if self.state.selected >= self.files.len() {
                        self.state.selected = 0;
                    }
                }
            }
            Command::Dismiss(i) => {
                if i < self.messages.len() {
                    self.messages.remove(i);
                }
            }
        }
    }

    /// Draws the shown files into the GPU target sized to `size_px` and returns the
    /// egui texture that holds the picture, with each column's rectangle (pixels).
    fn render(
        &mut self,
        render_state: &eframe::egui_wgpu::RenderState,
        size_px: [u32; 2],
    ) -> (eframe::egui::TextureId, Vec<(String, [u32; 4])>) {
        let device = &render_state.device;
        let gpu = self.gpu.get_or_insert_with(|| {
            let renderer = Renderer::new(device, samples_for(&render_state.adapter.get_info()));
            let target = RenderTarget::new(device, &renderer, size_px);
            let texture =
                render_state
                    .renderer
                    .write()
                    .register_native_texture(device, target.view(), wgpu::FilterMode::Nearest);
            Gpu {
                renderer,
                target,
                texture,
            }
        });
        if gpu.target.size() != size_px {
            gpu.target = RenderTarget::new(device, &gpu.renderer, size_px);
            render_state.renderer.write().update_egui_texture_from_wgpu_texture(
                device,
                gpu.target.view(),
                wgpu::FilterMode::Nearest,
                gpu.texture,
            );
        }
        let shown: Vec<usize> = match self.state.layout {
            Layout::Single => vec![self.state.selected],
            Layout::SideBySide => (0..self.files.len()).collect(),
        };
        let (frame, overlays) = (self.state.frame(), self.state.overlays);
        for &i in &shown {
            self.files[i].scene(frame, &overlays);
        }
        let viewports = side_by_side(size_px, shown.len());
        let columns: Vec<(String, [u32; 4])> = shown
            .iter()
            .zip(&viewports)
            .map(|(&i, v)| (self.files[i].name(), *v))
            .collect();
        let views: Vec<View<'_>> = shown
            .iter()
            .zip(viewports)
            .map(|(&i, viewport)| View {
                scene: &self.files[i].cached.as_ref().expect("built above").2,
                camera: &self.state.camera,
                viewport,
            })
            .collect();
        gpu.renderer.render(device, &render_state.queue, &gpu.target, &views);
        (gpu.texture, columns)
    }
}

impl eframe::App for ViewerApp<'_> {
    fn ui(&mut self, ui: &mut eframe::egui::Ui, frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        let mut commands = ui::input_commands(&ctx, &self.state, self.files.len());
        if self.state.playing {
            commands.push(Command::View(ViewCommand::Advance(ctx.input(|i| i.stable_dt) as f64)));
            ctx.request_repaint();
        }
        ui::top_bar_ui(ui, &self.files, &self.state, &self.messages, &mut commands);
        if self.files.is_empty() {
            ui::empty_ui(ui);
        } else {
            let file = &self.files[self.state.selected];
            ui::timeline_ui(ui, file.inputs.sequence(), &self.state, &self.timeline(), &mut commands);
            ui::side_panel_ui(ui, file, &self.state, &mut commands);
            eframe::egui::CentralPanel::default().show(ui, |ui| {
                let rect = ui.available_rect_before_wrap();
                let ppp = ctx.pixels_per_point();
                let size_px = [
                    (rect.width() * ppp).round() as u32,
                    (rect.height() * ppp).round() as u32,
                ];
                match frame.wgpu_render_state() {
                    Some(rs) if size_px[0] > 0 && size_px[1] > 0 => {
                        let (texture, columns) = self.render(rs, size_px);
                        ui::viewport_ui(ui, rect, texture, &columns, ppp, &mut commands);
                    }
                    Some(_) => {}
                    None => {
                        ui.label("This window has no wgpu renderer.");
                    }
                }
            });
        }
        ui::help_ui(&ctx, &self.state, &mut commands);
        for command in commands {
            self.apply(command);
        }

        self.report.frames_drawn += 1;
        self.report.last_frame = self.state.frame();
        self.report.files_open = self.files.len();
        self.report.messages.clone_from(&self.messages);
        if let Some(n) = self.quit_after_frames {
            if self.report.frames_drawn >= n {
                ctx.send_viewport_cmd(eframe::egui::ViewportCommand::Close);
            }
            ctx.request_repaint();
        }
    }
}

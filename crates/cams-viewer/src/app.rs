//! The window: eframe with wgpu. The app owns the data (open files) and the
//! [`ViewState`]; the `*_ui` functions in [`ui`] read them and emit [`Command`]s, which
//! [`ViewerApp::apply`] carries out in one place after each frame's UI. The 3D views
//! are drawn by the [`Renderer`] inside egui's render pass, through a paint callback.

mod ui;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use cams_core::hand::HandModel;

use crate::ViewerError;
use crate::camera::Camera;
use crate::headless::side_by_side;
use crate::render::{DEPTH_FORMAT, PassFormat, Renderer, View};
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
        // The 3D is depth-tested inside egui's pass (the renderer's depth format).
        depth_buffer: 32,
        ..Default::default()
    };
    let result = eframe::run_native(
        "cams view",
        native,
        Box::new(|cc| {
            let render_state = cc
                .wgpu_render_state
                .as_ref()
                .ok_or("eframe started without its wgpu renderer")?;
            // One sample: egui owns the pass, and multisampling it would cost a software
            // rasterizer 4 to 5 times the frame.
            let format = PassFormat {
                color: render_state.target_format,
                depth: DEPTH_FORMAT,
                samples: 1,
            };
            let renderer = Renderer::new(&render_state.device, format);
            render_state.renderer.write().callback_resources.insert(renderer);
            Ok(Box::new(ViewerApp::new(options, &mut report)))
        }),
    );
    result.map_err(|e| ViewerError::Window(format!("the window did not open: {e} (--screenshot needs no display)")))?;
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
    cached: Option<(usize, Overlays, Arc<Scene>)>,
}

impl OpenFile {
    fn load(path: &Path, model: &HandModel) -> Result<Self, String> {
        let sequence = cams_io::read_sequence_glb(path).map_err(|e| e.to_string())?;
        let inputs = SceneInputs::new(sequence, model).map_err(|e| format!("{}: {e}", path.display()))?;
        let (lo, hi) = inputs.framed_bounds();
        Ok(Self {
            path: path.to_path_buf(),
            series: inputs.frame_series(),
            // The window's 3D area is wider than tall; narrower columns back off.
            home: Camera::framing(lo, hi, 1.0),
            inputs,
            cached: None,
        })
    }

    fn scene(&mut self, frame: usize, overlays: &Overlays) -> Arc<Scene> {
        let frame = frame.min(self.inputs.sequence().num_frames() - 1);
        match &self.cached {
            Some((f, o, scene)) if *f == frame && o == overlays => scene.clone(),
            _ => {
                let built = Arc::new(scene(&self.inputs, frame, overlays));
                self.cached = Some((frame, *overlays, built.clone()));
                built
            }
        }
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

/// One frame's 3D views (scene, camera, viewport in window pixels), for egui's paint
/// callback: prepared (uploaded) before egui's pass, painted inside it.
struct ViewsCallback(Vec<(Arc<Scene>, Camera, [u32; 4])>);

impl eframe::egui_wgpu::CallbackTrait for ViewsCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &eframe::egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut eframe::egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(renderer) = resources.get_mut::<Renderer>() {
            let views: Vec<View<'_>> = self
                .0
                .iter()
                .map(|(scene, camera, viewport)| View {
                    scene,
                    camera,
                    viewport: *viewport,
                })
                .collect();
            renderer.prepare(device, queue, &views);
        }
        Vec::new()
    }

    fn paint(
        &self,
        info: eframe::egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &eframe::egui_wgpu::CallbackResources,
    ) {
        if let Some(renderer) = resources.get::<Renderer>() {
            let clip = info.clip_rect_in_pixels();
            let clip = [clip.left_px, clip.top_px, clip.width_px, clip.height_px].map(|v| v.max(0) as u32);
            renderer.paint(pass, clip, true);
        }
    }
}

struct ViewerApp<'a> {
    files: Vec<OpenFile>,
    state: ViewState,
    messages: Vec<String>,
    hand_model: HandModel,
    quit_after_frames: Option<u64>,
    report: &'a mut WindowReport,
}

impl<'a> ViewerApp<'a> {
    fn new(options: WindowOptions, report: &'a mut WindowReport) -> Self {
        let mut app = Self {
            files: Vec::new(),
            state: ViewState::new(
                Camera::framing(glam::Vec3::splat(-0.2), glam::Vec3::splat(0.2), 1.0),
                options.overlays,
            ),
            messages: Vec::new(),
            hand_model: options.hand_model,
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
                    // The selection stays on the same file, or moves to a neighbour.
                    let selected = self.state.selected;
                    let selected = if i < selected { selected - 1 } else { selected };
                    let selected = selected.min(self.files.len().saturating_sub(1));
                    let timeline = self.timeline();
                    self.state.apply(ViewCommand::Select(selected), &timeline);
                }
            }
            Command::Dismiss(i) => {
                if i < self.messages.len() {
                    self.messages.remove(i);
                }
            }
        }
    }

    /// The shown files' views for the window rectangle `rect_px` (x, y, width, height
    /// in window pixels), with each file's name.
    fn views(&mut self, rect_px: [u32; 4]) -> (ViewsCallback, Vec<(String, [u32; 4])>) {
        let shown: Vec<usize> = match self.state.layout {
            Layout::Single => vec![self.state.selected],
            Layout::SideBySide => (0..self.files.len()).collect(),
        };
        let (frame, overlays, camera) = (self.state.frame(), self.state.overlays, self.state.camera);
        let [x, y, w, h] = rect_px;
        let mut views = Vec::with_capacity(shown.len());
        let mut names = Vec::with_capacity(shown.len());
        for (&i, [cx, cy, cw, ch]) in shown.iter().zip(side_by_side([w, h], shown.len())) {
            let viewport = [x + cx, y + cy, cw, ch];
            let camera = camera.fitted(cw as f32 / ch.max(1) as f32);
            views.push((self.files[i].scene(frame, &overlays), camera, viewport));
            names.push((self.files[i].name(), viewport));
        }
        (ViewsCallback(views), names)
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
                // Window pixels, rounded as egui rounds the callback's viewport.
                let [x0, y0, x1, y1] =
                    [rect.min.x, rect.min.y, rect.max.x, rect.max.y].map(|v| (v * ppp).round().max(0.0) as u32);
                if frame.wgpu_render_state().is_none() {
                    ui.label("This window has no wgpu renderer.");
                } else if x1 > x0 && y1 > y0 {
                    let (callback, columns) = self.views([x0, y0, x1 - x0, y1 - y0]);
                    ui.painter()
                        .add(eframe::egui_wgpu::Callback::new_paint_callback(rect, callback));
                    ui::viewport_ui(ui, rect, &columns, ppp, &mut commands);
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

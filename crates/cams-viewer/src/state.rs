//! The view state (which file, which frame, playback, overlays, camera) and the only
//! way to change it: [`ViewState::apply`] of a [`ViewCommand`]. UI code emits commands;
//! nothing else writes the state.

use crate::camera::Camera;
use crate::scene::{Overlay, Overlays};

/// The slowest and fastest playback speeds (1 = real time).
pub const SPEED_RANGE: [f64; 2] = [0.05, 4.0];

/// How several open files are shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// The selected file only.
    Single,
    /// Every file in its own column, on the same frame, from the same camera.
    SideBySide,
}

/// A change to the view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ViewCommand {
    /// Play if paused (from the start when paused on the last frame), else pause.
    TogglePlay,
    /// Advances playback by this much wall time, seconds (sent once per drawn frame).
    Advance(f64),
    /// Goes to a frame and pauses.
    SetFrame(usize),
    /// Steps this many frames (negative: back) and pauses.
    Step(i64),
    /// The first frame.
    First,
    /// The last frame.
    Last,
    /// Sets the playback speed (clamped into [`SPEED_RANGE`]).
    SetSpeed(f64),
    /// Loops at the end or stops there.
    SetLoop(bool),
    /// Turns an overlay on or off.
    SetOverlay(Overlay, bool),
    /// Shows the file with this index.
    Select(usize),
    /// Single or side by side.
    SetLayout(Layout),
    /// Orbits by a pointer drag of (dx, dy) pixels in a viewport this many pixels tall.
    Orbit {
        /// Horizontal drag, pixels.
        dx: f32,
        /// Vertical drag, pixels.
        dy: f32,
        /// Viewport height, pixels.
        height: f32,
    },
    /// Pans by a pointer drag (same units as [`ViewCommand::Orbit`]).
    Pan {
        /// Horizontal drag, pixels.
        dx: f32,
        /// Vertical drag, pixels.
        dy: f32,
        /// Viewport height, pixels.
        height: f32,
    },
    /// Zooms by a factor (above 1: closer).
    Zoom(f32),
    /// Back to the camera that frames the object.
    ResetView,
    /// Shows or hides the keyboard help.
    ToggleHelp,
}

/// What the state's commands are applied against: the shown sequence(s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timeline {
    /// Frames (the longest shown sequence's).
    pub frames: usize,
    /// Frames per second of the selected sequence.
    pub fps: f64,
    /// How many files are open.
    pub files: usize,
    /// The camera that frames the selected sequence's object.
    pub home: Camera,
}

/// Everything about how the sequences are shown.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    /// The selected file.
    pub selected: usize,
    /// Single or side by side.
    pub layout: Layout,
    /// The playhead, in frames (fractional while playing).
    pub time: f64,
    /// Whether playback runs.
    pub playing: bool,
    /// Playback speed, 1 = real time.
    pub speed: f64,
    /// Whether playback loops.
    pub looping: bool,
    /// The overlays.
    pub overlays: Overlays,
    /// The camera (shared by all columns).
    pub camera: Camera,
    /// Whether the keyboard help shows.
    pub show_help: bool,
}

impl ViewState {
    /// A paused view of frame 0 through `camera`.
    pub fn new(camera: Camera, overlays: Overlays) -> Self {
        Self {
            selected: 0,
            layout: Layout::Single,
            time: 0.0,
            playing: false,
            speed: 1.0,
            looping: true,
            overlays,
            camera,
            show_help: false,
        }
    }

    /// The frame shown.
    pub fn frame(&self) -> usize {
        self.time.max(0.0).floor() as usize
    }

    /// Applies one command.
    pub fn apply(&mut self, command: ViewCommand, timeline: &Timeline) {
        let last = timeline.frames.saturating_sub(1);
        let go_to = |state: &mut Self, frame: i64| {
            state.time = frame.clamp(0, last as i64) as f64;
            state.playing = false;
        };
        match command {
            ViewCommand::TogglePlay => {
                if !self.playing && self.frame() >= last && !self.looping {
                    self.time = 0.0;
                }
                self.playing = !self.playing;
            }
            ViewCommand::Advance(dt) => {
                if !self.playing {
                    return;
                }
                let n = timeline.frames.max(1) as f64;
                self.time += dt * self.speed * timeline.fps;
                if self.time >= n {
                    if self.looping {
                        self.time = self.time.rem_euclid(n);
                    } else {
                        self.time = last as f64;
                        self.playing = false;
                    }
                }
            }
            ViewCommand::SetFrame(f) => go_to(self, f as i64),
            ViewCommand::Step(n) => go_to(self, self.frame() as i64 + n),
            ViewCommand::First => go_to(self, 0),
            ViewCommand::Last => go_to(self, last as i64),
            ViewCommand::SetSpeed(s) => self.speed = s.clamp(SPEED_RANGE[0], SPEED_RANGE[1]),
            ViewCommand::SetLoop(on) => self.looping = on,
            ViewCommand::SetOverlay(o, on) => self.overlays.set(o, on),
            ViewCommand::Select(i) => {
                if i < timeline.files {
                    self.selected = i;
                }
            }
            ViewCommand::SetLayout(layout) => self.layout = layout,
            ViewCommand::Orbit { dx, dy, height } => self.camera.orbit(dx, dy, height),
            ViewCommand::Pan { dx, dy, height } => self.camera.pan(dx, dy, height),
            ViewCommand::Zoom(f) => self.camera.zoom(f),
            ViewCommand::ResetView => self.camera = timeline.home,
            ViewCommand::ToggleHelp => self.show_help = !self.show_help,
        }
        // A file switch or a shorter file keeps the playhead inside the timeline.
        self.time = self.time.min(last as f64 + 0.999_999);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn timeline() -> Timeline {
        Timeline {
            frames: 10,
            fps: 30.0,
            files: 2,
            home: Camera::framing(Vec3::ZERO, Vec3::ONE, 1.0),
        }
    }

    fn state() -> ViewState {
        ViewState::new(timeline().home, Overlays::default())
    }

    #[test]
    fn playback_advances_by_wall_time_and_speed_and_loops() {
        let t = timeline();
        let mut s = state();
        s.apply(ViewCommand::Advance(1.0), &t);
        assert_eq!(s.frame(), 0, "paused playback does not move");
        s.apply(ViewCommand::TogglePlay, &t);
        s.apply(ViewCommand::Advance(0.1), &t);
        assert_eq!(s.frame(), 3);
        s.apply(ViewCommand::SetSpeed(0.5), &t);
        s.apply(ViewCommand::Advance(0.2), &t);
        assert_eq!(s.frame(), 6);
        s.apply(ViewCommand::Advance(0.2), &t);
        // 6 + 3 = 9, then 9 + 3 = 12 wraps to 2.
        assert_eq!(s.frame(), 9);
        s.apply(ViewCommand::Advance(0.2), &t);
        assert_eq!(s.frame(), 2);
        assert!(s.playing);
    }

    #[test]
    fn without_loop_playback_stops_on_the_last_frame_and_restarts_from_the_first() {
        let t = timeline();
        let mut s = state();
        s.apply(ViewCommand::SetLoop(false), &t);
        s.apply(ViewCommand::TogglePlay, &t);
        s.apply(ViewCommand::Advance(5.0), &t);
        assert_eq!((s.frame(), s.playing), (9, false));
        s.apply(ViewCommand::TogglePlay, &t);
        assert_eq!((s.frame(), s.playing), (0, true));
    }

    #[test]
    fn stepping_and_jumping_pause_and_clamp() {
        let t = timeline();
        let mut s = state();
        s.apply(ViewCommand::TogglePlay, &t);
        s.apply(ViewCommand::Step(3), &t);
        assert_eq!((s.frame(), s.playing), (3, false));
        s.apply(ViewCommand::Step(-10), &t);
        assert_eq!(s.frame(), 0);
        s.apply(ViewCommand::SetFrame(500), &t);
        assert_eq!(s.frame(), 9);
        s.apply(ViewCommand::First, &t);
        assert_eq!(s.frame(), 0);
        s.apply(ViewCommand::Last, &t);
        assert_eq!(s.frame(), 9);
        // A shorter file pulls the playhead in.
        s.apply(ViewCommand::Select(1), &Timeline { frames: 4, ..t });
        assert_eq!((s.selected, s.frame()), (1, 3));
        s.apply(ViewCommand::Select(7), &t);
        assert_eq!(s.selected, 1, "no such file");
    }

    #[test]
    fn camera_commands_move_the_camera_and_reset_restores_home() {
        let t = timeline();
        let mut s = state();
        s.apply(
            ViewCommand::Orbit {
                dx: 40.0,
                dy: 10.0,
                height: 400.0,
            },
            &t,
        );
        s.apply(ViewCommand::Zoom(2.0), &t);
        s.apply(
            ViewCommand::Pan {
                dx: 5.0,
                dy: 5.0,
                height: 400.0,
            },
            &t,
        );
        assert_ne!(s.camera, t.home);
        s.apply(ViewCommand::ResetView, &t);
        assert_eq!(s.camera, t.home);
    }

    #[test]
    fn overlays_speed_and_help_toggle() {
        let t = timeline();
        let mut s = state();
        s.apply(ViewCommand::SetOverlay(Overlay::Skeleton, true), &t);
        assert!(s.overlays.skeleton);
        s.apply(ViewCommand::SetSpeed(100.0), &t);
        assert_eq!(s.speed, SPEED_RANGE[1]);
        s.apply(ViewCommand::ToggleHelp, &t);
        assert!(s.show_help);
        s.apply(ViewCommand::SetLayout(Layout::SideBySide), &t);
        assert_eq!(s.layout, Layout::SideBySide);
    }
}

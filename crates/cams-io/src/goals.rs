//! `goals.toml`: the serde mirror ([`GoalsFile`]) and its one validation into
//! [`SynthRequest`], with errors that name the line, column and key.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use cams_core::hand::{AnatomicalFrames, HandParams, NUM_POSE, Preset};
use cams_core::mesh::{MAX_COORDINATE_M, within_reach};
use cams_core::object::{
    ArticulatedObject, Category, GoalSequence, Joint, JointKind, ObjectState, ObjectTrajectory, Part, Rigid, StageGoal,
    TrajectoryError, stage_end_frames,
};
use cams_core::request::{ObjectSource, SynthRequest, default_initial_hand, hand_orientation, rotation_from_euler_deg};
use glam::{DQuat, DVec3};
use serde::Deserialize;
use toml::Spanned;

use crate::error::shown;
use crate::{Error, read_mesh};

/// Frames per second when the file does not say.
pub const DEFAULT_FPS: f64 = 30.0;
/// Largest angle a rotation may give, degrees: two turns, as a pose's joints.
const MAX_ANGLE_DEG: f64 = 720.0;
/// Highest frame rate accepted.
pub(crate) const MAX_FPS: f64 = 1000.0;
/// The last frame a task may reach (20 minutes at 30 fps): the synthesizer's memory
/// grows by about 25 kB a frame, and a typo in a duration should get an error, not
/// exhaust memory.
const MAX_LAST_FRAME: usize = 36_000;

/// What kind of mistake a goals file has (for tests and tools; people read the message).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GoalsErrorKind {
    /// Not valid TOML.
    Syntax,
    /// A key cams does not know.
    UnknownKey,
    /// A required key is absent.
    MissingField,
    /// A value of the wrong type or length, or a conflicting combination.
    WrongType,
    /// NaN or infinity.
    NotFinite,
    /// A category cams does not know.
    UnknownCategory,
    /// A part name the object does not have.
    UnknownPart,
    /// The object's parts do not match the category.
    PartCount,
    /// The number of stages does not match the category's task.
    StageCount,
    /// A duration or frame rate that is zero, negative or too short for one frame.
    BadDuration,
    /// A joint value beyond the joint's limits.
    JointLimit,
    /// A part pose that its joint cannot reach.
    OffJoint,
    /// A mesh file that cannot be used.
    Mesh,
    /// A joint specification that cannot be used.
    BadJoint,
    /// The built-in generator refused the instance (e.g. its size).
    Generate,
    /// A number no hand could have: a joint turned more than twice, a wrist far away.
    OutOfRange,
}

/// Makes the built-in object instances; the CLI passes `cams-shapes`' generator, so that
/// this crate stays independent of it.
pub trait ObjectGenerator {
    /// The instance of `category` for `seed`, with its main dimension overridden to
    /// `size` metres when given; `Err` says why not.
    fn generate(&self, category: Category, seed: u64, size: Option<f64>) -> Result<ArticulatedObject, String>;
}

impl<F> ObjectGenerator for F
where
    F: Fn(Category, u64, Option<f64>) -> Result<ArticulatedObject, String>,
{
    fn generate(&self, category: Category, seed: u64, size: Option<f64>) -> Result<ArticulatedObject, String> {
        self(category, seed, size)
    }
}

/// What validation needs besides the file.
pub struct GoalsContext<'a> {
    /// Makes built-in instances.
    pub generator: &'a dyn ObjectGenerator,
    /// The hand model's anatomical frames (to pose presets).
    pub frames: &'a AnatomicalFrames,
}

/// The file as written: every field as TOML has it, with its place in the file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalsFile {
    /// Category name.
    pub category: Spanned<String>,
    /// Frames per second.
    pub fps: Option<Spanned<f64>>,
    /// The object.
    pub object: Spanned<ObjectSpec>,
    /// The initial hand.
    pub hand: Option<Spanned<HandSpec>>,
    /// The stages, `[[stage]]`.
    pub stage: Option<Spanned<Vec<Spanned<StageSpec>>>>,
}

/// `[object]`: a generated instance or mesh files, and its starting state.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// `generate = { seed = 7, size = 0.32 }`.
    pub generate: Option<Spanned<GenerateSpec>>,
    /// `[[object.part]]` entries.
    pub part: Option<Spanned<Vec<Spanned<PartSpec>>>>,
    /// `[[object.joint]]` entries.
    pub joint: Option<Spanned<Vec<Spanned<JointSpec>>>>,
    /// `[object.start.<part>]`: the state at time 0.
    pub start: Option<BTreeMap<String, Spanned<PartGoalSpec>>>,
}

/// A built-in instance.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerateSpec {
    /// Instance seed.
    pub seed: Spanned<u64>,
    /// Main dimension, metres.
    pub size: Option<Spanned<f64>>,
}

/// A part from a mesh file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// The category's part name.
    pub name: Spanned<String>,
    /// Mesh path (OBJ, glTF, GLB), relative to the goals file.
    pub mesh: Spanned<String>,
}

/// A joint between two mesh parts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Joint name.
    pub name: Spanned<String>,
    /// Parent part name.
    pub parent: Spanned<String>,
    /// Child part name.
    pub child: Spanned<String>,
    /// `revolute`, `prismatic` or `fixed`.
    pub kind: Spanned<String>,
    /// Axis in the parent's frame.
    pub axis: Option<Spanned<Numbers<3>>>,
    /// A point on a revolute axis, parent frame, metres.
    pub pivot: Option<Spanned<Numbers<3>>>,
    /// Revolute limits, degrees.
    pub limits_deg: Option<Spanned<Numbers<2>>>,
    /// Prismatic limits, metres.
    pub limits_m: Option<Spanned<Numbers<2>>>,
}

/// A part's goal: a full pose, or a joint value.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartGoalSpec {
    /// World position, metres.
    pub position: Option<Spanned<Numbers<3>>>,
    /// World rotation.
    pub rotation: Option<Spanned<RotationSpec>>,
    /// Revolute joint value, degrees.
    pub angle_deg: Option<Spanned<f64>>,
    /// Prismatic joint value, metres.
    pub offset_m: Option<Spanned<f64>>,
}

/// A rotation, in exactly one of three forms.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotationSpec {
    /// Quaternion (x, y, z, w).
    pub quat_xyzw: Option<[f64; 4]>,
    /// Degrees about the fixed x, then y, then z axes.
    pub euler_deg: Option<[f64; 3]>,
    /// Axis (with `angle_deg`).
    pub axis: Option<[f64; 3]>,
    /// Angle about `axis`, degrees.
    pub angle_deg: Option<f64>,
}

/// `[hand]`: the hand at frame 0.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// A named finger pose: flat, relaxed, fist, pinch.
    pub preset: Option<Spanned<String>>,
    /// MANO's 48 axis-angle numbers (radians).
    pub pose: Option<Spanned<Vec<f64>>>,
    /// Wrist position, world, metres.
    pub wrist: Option<Spanned<Numbers<3>>>,
    /// Global orientation with a preset.
    pub rotation: Option<Spanned<RotationSpec>>,
}

/// Exactly `N` numbers, as a TOML array: serde's fixed arrays take the first `N` of a
/// longer list and drop the rest without a word.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Numbers<const N: usize>(pub [f64; N]);

impl<'de, const N: usize> Deserialize<'de> for Numbers<N> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let values = Vec::<f64>::deserialize(deserializer)?;
        <[f64; N]>::try_from(values.as_slice())
            .map(Numbers)
            .map_err(|_| serde::de::Error::invalid_length(values.len(), &format!("{N} numbers").as_str()))
    }
}

/// `[[stage]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// Stage name.
    pub name: Option<Spanned<String>>,
    /// Duration, seconds.
    pub duration_secs: Spanned<f64>,
    /// `[stage.goal.<part>]`: where parts are when the stage ends.
    pub goal: Option<BTreeMap<String, Spanned<PartGoalSpec>>>,
}

/// The file's text and name, for turning spans into places.
struct Source<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Source<'_> {
    fn error(&self, span: Range<usize>, key: &str, kind: GoalsErrorKind, message: impl Into<String>) -> Error {
        let (line, column) = crate::error::line_col(self.text, span.start);
        Error::Goals {
            path: self.path.to_path_buf(),
            line,
            column,
            key: key.to_string(),
            kind,
            message: message.into(),
        }
    }
}

/// Reads and validates a goals file.
pub fn read_goals(path: &Path, ctx: &GoalsContext<'_>) -> Result<SynthRequest, Error> {
    let text = Error::read_text(path)?;
    parse_goals(&text, path, ctx)
}

/// Validates goals text; `path` names the file in errors and anchors relative mesh paths.
pub fn parse_goals(text: &str, path: &Path, ctx: &GoalsContext<'_>) -> Result<SynthRequest, Error> {
    let src = Source { path, text };
    if let Err(e) = text.parse::<toml::Table>() {
        let span = e.span().unwrap_or(0..0);
        return Err(src.error(span, "", GoalsErrorKind::Syntax, crate::error::toml_message(text, &e)));
    }
    let file: GoalsFile = toml::from_str(text).map_err(|e| serde_error(&src, &e))?;
    Validator { src: &src, ctx }.request(file)
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or_default().trim().to_string()
}

/// Turns serde's message into an error of the right kind, with a did-you-mean for
/// unknown keys.
fn serde_error(src: &Source<'_>, e: &toml::de::Error) -> Error {
    let span = e.span().unwrap_or(0..0);
    let message = first_line(e.message());
    let names: Vec<&str> = message.split('`').skip(1).step_by(2).collect();
    let (kind, key, message) = if message.starts_with("unknown field") {
        let unknown = names.first().copied().unwrap_or_default();
        let hint = closest(unknown, &names[1..])
            .map(|c| format!("; did you mean `{c}`?"))
            .unwrap_or_default();
        (
            GoalsErrorKind::UnknownKey,
            unknown.to_string(),
            format!("{message}{hint}"),
        )
    } else if message.starts_with("missing field") {
        let missing = names.first().copied().unwrap_or_default();
        (GoalsErrorKind::MissingField, missing.to_string(), message)
    } else {
        // The key is what stands left of `=` on the line the span starts on.
        let line_start = src.text[..span.start.min(src.text.len())]
            .rfind('\n')
            .map_or(0, |i| i + 1);
        let line = src.text[line_start..].lines().next().unwrap_or_default();
        let key = line
            .split('=')
            .next()
            .filter(|_| line.contains('='))
            .unwrap_or_default()
            .trim();
        (
            GoalsErrorKind::WrongType,
            key.trim_matches(['[', ']', ' ']).to_string(),
            message,
        )
    };
    src.error(span, &key, kind, message)
}

/// The candidate nearest to `word` by edit distance, if near enough to be a typo.
fn closest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    let distance = |a: &str, b: &str| {
        let b: Vec<char> = b.chars().collect();
        let mut row: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.chars().enumerate() {
            let mut prev = row[0];
            row[0] = i + 1;
            for (j, cb) in b.iter().enumerate() {
                let cur = row[j + 1];
                row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
                prev = cur;
            }
        }
        row[b.len()]
    };
    candidates
        .iter()
        .map(|c| (distance(word, c), *c))
        .filter(|(d, c)| *d <= (c.len().max(word.len()) / 3).max(2))
        .min()
        .map(|(_, c)| c)
}

struct Validator<'a> {
    src: &'a Source<'a>,
    ctx: &'a GoalsContext<'a>,
}

type Res<T> = Result<T, Error>;

impl Validator<'_> {
    fn err(&self, span: Range<usize>, key: &str, kind: GoalsErrorKind, message: impl Into<String>) -> Error {
        self.src.error(span, key, kind, message)
    }

    fn finite(&self, v: &Spanned<f64>, key: &str) -> Res<f64> {
        let x = *v.get_ref();
        if x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(
                v.span(),
                key,
                GoalsErrorKind::NotFinite,
                format!("must be a finite number, found {x}"),
            ))
        }
    }

    fn finite_array<const N: usize>(&self, v: &Spanned<Numbers<N>>, key: &str) -> Res<[f64; N]> {
        let a = v.get_ref().0;
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(self.err(
                v.span(),
                key,
                GoalsErrorKind::NotFinite,
                format!("must hold finite numbers, found {a:?}"),
            ))
        }
    }

    /// A finite point within [`MAX_COORDINATE_M`] of the origin (a part's position, a
    /// joint's pivot), metres.
    fn point(&self, v: &Spanned<Numbers<3>>, key: &str) -> Res<DVec3> {
        let p = DVec3::from_array(self.finite_array(v, key)?);
        if within_reach(p) {
            Ok(p)
        } else {
            Err(self.err(
                v.span(),
                key,
                GoalsErrorKind::OutOfRange,
                format!(
                    "{:?} is more than {MAX_COORDINATE_M} m from the origin (metres)",
                    p.to_array()
                ),
            ))
        }
    }

    fn request(&self, file: GoalsFile) -> Res<SynthRequest> {
        let category = self.category(&file.category)?;
        let fps = match &file.fps {
            None => DEFAULT_FPS,
            Some(v) => {
                let fps = self.finite(v, "fps")?;
                if !(fps > 0.0 && fps <= MAX_FPS) {
                    return Err(self.err(
                        v.span(),
                        "fps",
                        GoalsErrorKind::BadDuration,
                        format!("must be in (0, {MAX_FPS}], found {}", shown(fps, None)),
                    ));
                }
                fps
            }
        };
        let object_span = file.object.span();
        let spec = file.object.into_inner();
        let (object, object_source) = self.object(category, &spec, object_span)?;
        let rest = object.rest_state(Rigid::IDENTITY);
        let initial = match &spec.start {
            Some(goals) => self.apply_goals(&object, &rest, goals, "object.start")?,
            None => rest,
        };
        let stages_spec = file.stage.ok_or_else(|| {
            self.err(
                0..0,
                "stage",
                GoalsErrorKind::MissingField,
                "no `[[stage]]`: a task needs its stages, each with `duration_secs`",
            )
        })?;
        let info = category.info();
        if stages_spec.get_ref().len() != info.stages.len() {
            let names: Vec<&str> = info.stages.iter().map(|s| s.name).collect();
            return Err(self.err(
                stages_spec.span(),
                "stage",
                GoalsErrorKind::StageCount,
                format!(
                    "the {} task has {} stages ({}), found {}",
                    info.name,
                    info.stages.len(),
                    names.join(", "),
                    stages_spec.get_ref().len()
                ),
            ));
        }
        let mut stages = Vec::new();
        let mut state = initial.clone();
        for (i, stage) in stages_spec.get_ref().iter().enumerate() {
            let key = format!("stage[{i}]");
            let s = stage.get_ref();
            let duration = self.finite(&s.duration_secs, &format!("{key}.duration_secs"))?;
            if duration <= 0.0 {
                return Err(self.err(
                    s.duration_secs.span(),
                    &format!("{key}.duration_secs"),
                    GoalsErrorKind::BadDuration,
                    format!("must be positive, found {}", shown(duration, None)),
                ));
            }
            if let Some(goals) = &s.goal {
                state = self.apply_goals(&object, &state, goals, &format!("{key}.goal"))?;
            }
            stages.push(StageGoal {
                name: s
                    .name
                    .as_ref()
                    .map_or_else(|| info.stages[i].name.to_string(), |n| n.get_ref().clone()),
                duration_secs: duration,
                end: state.clone(),
            });
        }
        let durations: Vec<f64> = stages.iter().map(|s| s.duration_secs).collect();
        let duration_error = |stage: usize, message: String| {
            let span = stages_spec.get_ref()[stage].get_ref().duration_secs.span();
            self.err(
                span,
                &format!("stage[{stage}].duration_secs"),
                GoalsErrorKind::BadDuration,
                message,
            )
        };
        let too_long = |stage: usize| {
            duration_error(
                stage,
                format!(
                    "the task would run past frame {MAX_LAST_FRAME} by this stage's end at {fps} fps, \
                     the last cams synthesizes; shorten the stages or lower `fps`"
                ),
            )
        };
        match stage_end_frames(&durations, fps) {
            Err(TrajectoryError::StageTooShort { stage, .. }) => {
                return Err(duration_error(
                    stage,
                    format!("{} s is less than one frame at {fps} fps", durations[stage]),
                ));
            }
            // Past the library's own cap, so past this one too.
            Err(TrajectoryError::TooLong { stage, .. }) => return Err(too_long(stage)),
            Ok(ends) => {
                if let Some(stage) = ends.iter().position(|&end| end > MAX_LAST_FRAME) {
                    return Err(too_long(stage));
                }
            }
            // The rest (fps, no stages) is refused before, where it is typed.
            Err(_) => {}
        }
        let goals = GoalSequence { initial, stages };
        let trajectory = ObjectTrajectory::new(&goals, fps)
            .map_err(|e| self.err(stages_spec.span(), "stage", GoalsErrorKind::BadDuration, e.to_string()))?;
        let initial_hand = self.hand(file.hand.as_ref(), &object, &goals.initial)?;
        Ok(SynthRequest {
            category,
            fps,
            object,
            object_source,
            goals,
            initial_hand,
            trajectory,
        })
    }

    fn category(&self, name: &Spanned<String>) -> Res<Category> {
        Category::from_name(name.get_ref()).ok_or_else(|| {
            let names: Vec<&str> = Category::ALL.iter().map(|c| c.name()).collect();
            let hint = closest(name.get_ref(), &names)
                .map(|c| format!("; did you mean `{c}`?"))
                .unwrap_or_default();
            self.err(
                name.span(),
                "category",
                GoalsErrorKind::UnknownCategory,
                format!(
                    "unknown category `{}` (expected one of {}){hint}",
                    name.get_ref(),
                    names.join(", ")
                ),
            )
        })
    }

    fn object(
        &self,
        category: Category,
        spec: &ObjectSpec,
        span: Range<usize>,
    ) -> Res<(ArticulatedObject, ObjectSource)> {
        match (&spec.generate, &spec.part) {
            (Some(g), None) => {
                if let Some(j) = &spec.joint {
                    return Err(self.err(
                        j.span(),
                        "object.joint",
                        GoalsErrorKind::WrongType,
                        "joints come with `[[object.part]]` meshes; a generated instance has its own",
                    ));
                }
                let g = g.get_ref();
                let size = g
                    .size
                    .as_ref()
                    .map(|s| self.finite(s, "object.generate.size"))
                    .transpose()?;
                let seed = *g.seed.get_ref();
                let object = self.ctx.generator.generate(category, seed, size).map_err(|m| {
                    let span = g.size.as_ref().map_or(g.seed.span(), |s| s.span());
                    self.err(span, "object.generate", GoalsErrorKind::Generate, m)
                })?;
                Ok((object, ObjectSource::Generated { seed, size }))
            }
            (None, Some(parts)) => self.mesh_object(category, parts, spec.joint.as_ref()),
            (Some(g), Some(_)) => Err(self.err(
                g.span(),
                "object.generate",
                GoalsErrorKind::WrongType,
                "give either `generate` or `[[object.part]]` meshes, not both",
            )),
            (None, None) => Err(self.err(
                span,
                "object",
                GoalsErrorKind::MissingField,
                "needs `generate = { seed = ... }` or `[[object.part]]` entries with meshes",
            )),
        }
    }

    fn mesh_object(
        &self,
        category: Category,
        parts: &Spanned<Vec<Spanned<PartSpec>>>,
        joints: Option<&Spanned<Vec<Spanned<JointSpec>>>>,
    ) -> Res<(ArticulatedObject, ObjectSource)> {
        let info = category.info();
        let expected = info.parts.join(", ");
        if parts.get_ref().len() != info.parts.len() {
            return Err(self.err(
                parts.span(),
                "object.part",
                GoalsErrorKind::PartCount,
                format!(
                    "a {} has {} part(s) ({expected}), found {}",
                    info.name,
                    info.parts.len(),
                    parts.get_ref().len()
                ),
            ));
        }
        let base_dir = self.src.path.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut slots: Vec<Option<Part>> = vec![None; info.parts.len()];
        let mut files = vec![String::new(); info.parts.len()];
        for (i, p) in parts.get_ref().iter().enumerate() {
            let spec = p.get_ref();
            let name = spec.name.get_ref();
            let key = format!("object.part[{i}].name");
            let slot = info.parts.iter().position(|n| n == name).ok_or_else(|| {
                let hint = closest(name, info.parts)
                    .map(|c| format!("; did you mean `{c}`?"))
                    .unwrap_or_default();
                self.err(
                    spec.name.span(),
                    &key,
                    GoalsErrorKind::UnknownPart,
                    format!("a {} has no part `{name}` (its parts: {expected}){hint}", info.name),
                )
            })?;
            if slots[slot].is_some() {
                return Err(self.err(
                    spec.name.span(),
                    &key,
                    GoalsErrorKind::PartCount,
                    format!("part `{name}` is given twice"),
                ));
            }
            let mesh_path: PathBuf = base_dir.join(spec.mesh.get_ref());
            let mesh = read_mesh(&mesh_path).map_err(|e| {
                self.err(
                    spec.mesh.span(),
                    &format!("object.part[{i}].mesh"),
                    GoalsErrorKind::Mesh,
                    e.to_string(),
                )
            })?;
            files[slot] = spec.mesh.get_ref().clone();
            slots[slot] = Some(Part {
                name: name.clone(),
                mesh,
            });
        }
        let parts_out: Vec<Part> = slots.into_iter().map(|p| p.expect("every slot filled")).collect();
        let mut joints_out = Vec::new();
        let joint_specs: &[Spanned<JointSpec>] = joints.map_or(&[], |j| j.get_ref().as_slice());
        for (i, j) in joint_specs.iter().enumerate() {
            joints_out.push(self.joint(i, j, &parts_out)?);
        }
        let object = ArticulatedObject {
            category: Some(category),
            parts: parts_out,
            joints: joints_out,
        };
        if let Err(e) = object.validate() {
            let span = joints.map_or(parts.span(), |j| j.span());
            return Err(self.err(span, "object.joint", GoalsErrorKind::BadJoint, e.to_string()));
        }
        Ok((object, ObjectSource::Meshes(files)))
    }

    fn joint(&self, i: usize, spec: &Spanned<JointSpec>, parts: &[Part]) -> Res<Joint> {
        let j = spec.get_ref();
        let key = format!("object.joint[{i}]");
        let part_index = |name: &Spanned<String>, field: &str| -> Res<usize> {
            parts.iter().position(|p| &p.name == name.get_ref()).ok_or_else(|| {
                self.err(
                    name.span(),
                    &format!("{key}.{field}"),
                    GoalsErrorKind::UnknownPart,
                    format!("no part named `{}`", name.get_ref()),
                )
            })
        };
        let parent = part_index(&j.parent, "parent")?;
        let child = part_index(&j.child, "child")?;
        let axis = |what: &str| -> Res<DVec3> {
            let a = j.axis.as_ref().ok_or_else(|| {
                self.err(
                    spec.span(),
                    &format!("{key}.axis"),
                    GoalsErrorKind::MissingField,
                    format!("a {what} joint needs `axis`"),
                )
            })?;
            let v = DVec3::from_array(self.finite_array(a, &format!("{key}.axis"))?);
            if v.length() < 1e-9 {
                return Err(self.err(
                    a.span(),
                    &format!("{key}.axis"),
                    GoalsErrorKind::BadJoint,
                    "must not be zero",
                ));
            }
            Ok(v.normalize())
        };
        let limits = |field: &Option<Spanned<Numbers<2>>>, name: &str, scale: f64| -> Res<[f64; 2]> {
            let l = field.as_ref().ok_or_else(|| {
                self.err(
                    spec.span(),
                    &format!("{key}.{name}"),
                    GoalsErrorKind::MissingField,
                    format!("needs `{name}`"),
                )
            })?;
            let [lo, hi] = self.finite_array(l, &format!("{key}.{name}"))?;
            if lo > hi {
                return Err(self.err(
                    l.span(),
                    &format!("{key}.{name}"),
                    GoalsErrorKind::BadJoint,
                    format!("low {lo} is above high {hi}"),
                ));
            }
            // As sequence files take them: a hinge turns at most a full turn either way.
            if name == "limits_deg" && (lo.abs() > 360.0 || hi.abs() > 360.0) {
                return Err(self.err(
                    l.span(),
                    &format!("{key}.{name}"),
                    GoalsErrorKind::BadJoint,
                    format!("[{lo}, {hi}] passes a full turn (360)"),
                ));
            }
            Ok([lo * scale, hi * scale])
        };
        // A key of another kind of joint would be ignored without a word (degrees given to
        // a prismatic joint, a pivot to a fixed one).
        let foreign: &[(&str, Option<Range<usize>>)] = &[
            ("pivot", j.pivot.as_ref().map(Spanned::span)),
            ("limits_deg", j.limits_deg.as_ref().map(Spanned::span)),
            ("limits_m", j.limits_m.as_ref().map(Spanned::span)),
            ("axis", j.axis.as_ref().map(Spanned::span)),
        ];
        let takes: &[&str] = match j.kind.get_ref().as_str() {
            "revolute" => &["axis", "pivot", "limits_deg"],
            "prismatic" => &["axis", "limits_m"],
            _ => &[],
        };
        let kind_name = j.kind.get_ref();
        if ["revolute", "prismatic", "fixed"].contains(&kind_name.as_str())
            && let Some((name, Some(span))) = foreign
                .iter()
                .find(|(name, span)| span.is_some() && !takes.contains(name))
        {
            return Err(self.err(
                span.clone(),
                &format!("{key}.{name}"),
                GoalsErrorKind::BadJoint,
                format!(
                    "a {kind_name} joint has no `{name}` (it takes {})",
                    if takes.is_empty() {
                        "none of axis, pivot or limits".to_string()
                    } else {
                        takes.iter().map(|t| format!("`{t}`")).collect::<Vec<_>>().join(", ")
                    }
                ),
            ));
        }
        let kind = match j.kind.get_ref().as_str() {
            "revolute" => {
                let pivot = j.pivot.as_ref().ok_or_else(|| {
                    self.err(
                        spec.span(),
                        &format!("{key}.pivot"),
                        GoalsErrorKind::MissingField,
                        "a revolute joint needs `pivot`",
                    )
                })?;
                JointKind::Revolute {
                    axis: axis("revolute")?,
                    pivot: self.point(pivot, &format!("{key}.pivot"))?,
                    limits: limits(&j.limits_deg, "limits_deg", 1f64.to_radians())?,
                }
            }
            "prismatic" => JointKind::Prismatic {
                axis: axis("prismatic")?,
                limits: limits(&j.limits_m, "limits_m", 1.0)?,
            },
            "fixed" => JointKind::Fixed,
            other => {
                let hint = closest(other, &["revolute", "prismatic", "fixed"])
                    .map(|c| format!("; did you mean `{c}`?"))
                    .unwrap_or_default();
                return Err(self.err(
                    j.kind.span(),
                    &format!("{key}.kind"),
                    GoalsErrorKind::BadJoint,
                    format!("unknown joint kind `{other}` (expected revolute, prismatic or fixed){hint}"),
                ));
            }
        };
        Ok(Joint {
            name: j.name.get_ref().clone(),
            parent,
            child,
            kind,
            parent_from_child_rest: Rigid::IDENTITY,
        })
    }

    fn rotation(&self, r: &Spanned<RotationSpec>, key: &str) -> Res<DQuat> {
        let spec = r.get_ref();
        let bad = |kind, m: String| self.err(r.span(), key, kind, m);
        let forms = [spec.quat_xyzw.is_some(), spec.euler_deg.is_some(), spec.axis.is_some()];
        if forms.iter().filter(|f| **f).count() != 1 || spec.angle_deg.is_some() != spec.axis.is_some() {
            return Err(bad(
                GoalsErrorKind::WrongType,
                "give exactly one of `quat_xyzw = [x, y, z, w]`, `euler_deg = [x, y, z]`, or `axis` with `angle_deg`"
                    .into(),
            ));
        }
        let numbers: Vec<f64> = spec
            .quat_xyzw
            .iter()
            .flatten()
            .chain(spec.euler_deg.iter().flatten())
            .chain(spec.axis.iter().flatten())
            .chain(spec.angle_deg.iter())
            .copied()
            .collect();
        if numbers.iter().any(|x| !x.is_finite()) {
            return Err(bad(
                GoalsErrorKind::NotFinite,
                "rotations must hold finite numbers".into(),
            ));
        }
        // Angles past two turns are a slip (radians typed as degrees are far smaller):
        // as a pose's joints, a rotation's angles stay within 720 degrees.
        let angles = spec.euler_deg.iter().flatten().chain(spec.angle_deg.iter());
        if let Some(angle) = angles.copied().find(|a| a.abs() > MAX_ANGLE_DEG) {
            return Err(bad(
                GoalsErrorKind::OutOfRange,
                format!("an angle of {angle:e} degrees is more than two turns ({MAX_ANGLE_DEG} degrees)"),
            ));
        }
        if let Some(q) = spec.quat_xyzw {
            let q = DQuat::from_array(q);
            if q.length() < 1e-9 {
                return Err(bad(GoalsErrorKind::WrongType, "the quaternion must not be zero".into()));
            }
            return Ok(q.normalize());
        }
        if let Some(e) = spec.euler_deg {
            return Ok(rotation_from_euler_deg(e));
        }
        let axis = DVec3::from_array(spec.axis.unwrap_or_default());
        if axis.length() < 1e-9 {
            return Err(bad(GoalsErrorKind::WrongType, "the axis must not be zero".into()));
        }
        Ok(DQuat::from_axis_angle(
            axis.normalize(),
            spec.angle_deg.unwrap_or_default().to_radians(),
        ))
    }

    /// Applies `[.. .<part>]` goals to a state: the root's pose first, then joints.
    fn apply_goals(
        &self,
        object: &ArticulatedObject,
        base: &ObjectState,
        goals: &BTreeMap<String, Spanned<PartGoalSpec>>,
        prefix: &str,
    ) -> Res<ObjectState> {
        let names: Vec<&str> = object.parts.iter().map(|p| p.name.as_str()).collect();
        let mut indexed = Vec::new();
        for (name, spec) in goals {
            let part = object.part_index(name).ok_or_else(|| {
                let hint = closest(name, &names)
                    .map(|c| format!("; did you mean `{c}`?"))
                    .unwrap_or_default();
                self.err(
                    spec.span(),
                    &format!("{prefix}.{name}"),
                    GoalsErrorKind::UnknownPart,
                    format!(
                        "the object has no part `{name}` (its parts: {}){hint}",
                        names.join(", ")
                    ),
                )
            })?;
            indexed.push((part, name, spec));
        }
        indexed.sort_by_key(|(part, ..)| *part);
        let mut state = base.clone();
        for (part, name, spec) in indexed {
            let key = format!("{prefix}.{name}");
            let g = spec.get_ref();
            let has_pose = g.position.is_some() || g.rotation.is_some();
            let has_value = g.angle_deg.is_some() || g.offset_m.is_some();
            if has_pose && has_value {
                return Err(self.err(
                    spec.span(),
                    &key,
                    GoalsErrorKind::WrongType,
                    "give a pose (`position`, `rotation`) or a joint value (`angle_deg` / `offset_m`), not both",
                ));
            }
            if !has_pose && !has_value {
                return Err(self.err(
                    spec.span(),
                    &key,
                    GoalsErrorKind::MissingField,
                    "needs `position` / `rotation`, or `angle_deg` / `offset_m`",
                ));
            }
            let poses = object.part_poses(&state);
            let target = Rigid::new(
                match &g.rotation {
                    Some(r) => self.rotation(r, &format!("{key}.rotation"))?,
                    None => poses[part].rotation,
                },
                match &g.position {
                    Some(p) => self.point(p, &format!("{key}.position"))?,
                    None => poses[part].translation,
                },
            );
            let Some((ji, joint)) = object.joint_of(part) else {
                if has_value {
                    return Err(self.err(
                        spec.span(),
                        &key,
                        GoalsErrorKind::WrongType,
                        format!("`{name}` is the root part; it has no joint value, only a pose"),
                    ));
                }
                state.world_from_root = target;
                continue;
            };
            let value = if has_pose {
                let parent_from_child = poses[joint.parent].inverse() * target;
                joint.value_of(&parent_from_child).map_err(|(angle, dist)| {
                    self.err(
                        spec.span(),
                        &key,
                        GoalsErrorKind::OffJoint,
                        format!(
                            "this pose of `{name}` is {:.2} degrees and {:.2} mm away from any pose its joint `{}` allows",
                            angle.to_degrees(),
                            dist * 1e3,
                            joint.name
                        ),
                    )
                })?
            } else {
                match (&g.angle_deg, &g.offset_m, &joint.kind) {
                    (Some(a), None, JointKind::Revolute { .. }) => {
                        self.finite(a, &format!("{key}.angle_deg"))?.to_radians()
                    }
                    (None, Some(o), JointKind::Prismatic { .. }) => self.finite(o, &format!("{key}.offset_m"))?,
                    _ => {
                        return Err(self.err(
                            spec.span(),
                            &key,
                            GoalsErrorKind::WrongType,
                            format!("joint `{}` takes {}", joint.name, value_key(&joint.kind)),
                        ));
                    }
                }
            };
            let [lo, hi] = joint.limits();
            if value < lo - 1e-9 || value > hi + 1e-9 {
                let value_span = g
                    .angle_deg
                    .as_ref()
                    .or(g.offset_m.as_ref())
                    .map_or_else(|| spec.span(), |v| v.span());
                let (scale, unit) = match joint.kind {
                    JointKind::Revolute { .. } => (1f64.to_degrees(), "degrees"),
                    _ => (1.0, "m"),
                };
                return Err(self.err(
                    value_span,
                    &key,
                    GoalsErrorKind::JointLimit,
                    format!(
                        "{} {unit} is beyond joint `{}`'s limits [{:.2}, {:.2}]",
                        shown(value * scale, Some(2)),
                        joint.name,
                        lo * scale,
                        hi * scale
                    ),
                ));
            }
            state.joint_values[ji] = value;
        }
        Ok(state)
    }

    fn hand(
        &self,
        spec: Option<&Spanned<HandSpec>>,
        object: &ArticulatedObject,
        initial: &ObjectState,
    ) -> Res<HandParams> {
        let Some(spec) = spec else {
            return Ok(default_initial_hand(object, initial, self.ctx.frames, Preset::Relaxed));
        };
        let h = spec.get_ref();
        let wrist = h
            .wrist
            .as_ref()
            .map(|w| self.finite_array(w, "hand.wrist").map(DVec3::from_array))
            .transpose()?;
        if let (Some(w), Some(spanned)) = (wrist, &h.wrist)
            && let Some(message) = crate::pose::wrist_out_of_range(w, initial.world_from_root.translation, "the object")
        {
            return Err(self.err(spanned.span(), "hand.wrist", GoalsErrorKind::OutOfRange, message));
        }
        match (&h.pose, &h.preset) {
            (Some(pose), None) => {
                if h.rotation.is_some() {
                    return Err(self.err(
                        spec.span(),
                        "hand.rotation",
                        GoalsErrorKind::WrongType,
                        "with `pose`, the global orientation is `pose`'s first three numbers",
                    ));
                }
                let values = pose.get_ref();
                if values.len() != NUM_POSE {
                    return Err(self.err(
                        pose.span(),
                        "hand.pose",
                        GoalsErrorKind::WrongType,
                        format!(
                            "needs {NUM_POSE} numbers (16 joints x axis-angle), found {}",
                            values.len()
                        ),
                    ));
                }
                if values.iter().any(|v| !v.is_finite()) {
                    return Err(self.err(
                        pose.span(),
                        "hand.pose",
                        GoalsErrorKind::NotFinite,
                        "must hold finite numbers",
                    ));
                }
                let wrist = wrist.ok_or_else(|| {
                    self.err(
                        spec.span(),
                        "hand.wrist",
                        GoalsErrorKind::MissingField,
                        "a `pose` needs its `wrist` position",
                    )
                })?;
                let mut params = HandParams::flat(wrist);
                params.pose.copy_from_slice(values);
                if let Some(message) = crate::pose::pose_out_of_range(&params.pose) {
                    return Err(self.err(pose.span(), "hand.pose", GoalsErrorKind::OutOfRange, message));
                }
                Ok(params)
            }
            (None, Some(name)) => {
                let preset = Preset::from_name(name.get_ref()).ok_or_else(|| {
                    let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
                    let hint = closest(name.get_ref(), &names)
                        .map(|c| format!("; did you mean `{c}`?"))
                        .unwrap_or_default();
                    self.err(
                        name.span(),
                        "hand.preset",
                        GoalsErrorKind::WrongType,
                        format!(
                            "unknown preset `{}` (expected {}){hint}",
                            name.get_ref(),
                            names.join(", ")
                        ),
                    )
                })?;
                let default = default_initial_hand(object, initial, self.ctx.frames, preset);
                let global = match &h.rotation {
                    Some(r) => {
                        let q = self.rotation(r, "hand.rotation")?;
                        let (axis, angle) = q.to_axis_angle();
                        axis * angle
                    }
                    None => hand_orientation(-DVec3::Z, -DVec3::Y),
                };
                Ok(self
                    .ctx
                    .frames
                    .to_params(&preset.pose(global, wrist.unwrap_or(default.wrist))))
            }
            (Some(_), Some(p)) => Err(self.err(
                p.span(),
                "hand.preset",
                GoalsErrorKind::WrongType,
                "give `preset` or `pose`, not both",
            )),
            (None, None) => Err(self.err(
                spec.span(),
                "hand",
                GoalsErrorKind::MissingField,
                "needs `preset = \"relaxed\"` (with optional `wrist`, `rotation`) or `pose` with `wrist`",
            )),
        }
    }
}

fn value_key(kind: &JointKind) -> &'static str {
    match kind {
        JointKind::Revolute { .. } => "`angle_deg`",
        JointKind::Prismatic { .. } => "`offset_m`",
        JointKind::Fixed => "no value (it is fixed)",
    }
}

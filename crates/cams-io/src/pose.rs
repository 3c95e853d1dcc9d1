use std::path::Path;

use cams_core::hand::HandParams;
use cams_core::object::{ArticulatedObject, ObjectState};

use crate::Error;
use crate::goals::MAX_FPS;

/// Reads a hand pose from JSON: `{"pose": [48 numbers], "wrist": [x, y, z]}` (MANO's
/// axis-angle numbers in radians, joint 0 = global orientation; the wrist position in
/// metres). Errors name the key, the line and the column.
pub fn read_pose_file(path: &Path) -> Result<HandParams, Error> {
    let params: HandParams = crate::read_json(path)?;
    if !params.is_finite() {
        return Err(Error::invalid(path, "pose", "numbers must be finite"));
    }
    if let Some(message) = pose_out_of_range(&params.pose) {
        return Err(Error::invalid(path, "pose", message));
    }
    if let Some(message) = wrist_out_of_range(params.wrist, glam::DVec3::ZERO, "the world origin") {
        return Err(Error::invalid(path, "wrist", message));
    }
    Ok(params)
}

/// Largest rotation per joint a pose may hold, radians: two turns (any rotation needs at
/// most a half; beyond, the numbers are likely degrees, or garbage that posing would
/// turn into NaN).
const MAX_JOINT_ANGLE: f64 = 4.0 * std::f64::consts::PI;
/// Farthest a wrist may be from where it is measured from, metres (a pose file's world
/// origin, a goals file's object).
const MAX_WRIST_M: f64 = 100.0;

/// Why no hand could have this pose (per joint three axis-angle numbers, radians), if so.
pub(crate) fn pose_out_of_range(pose: &[f64]) -> Option<String> {
    let (joint, angle) = pose
        .chunks_exact(3)
        // Scaled by the largest component, so that 1e308 reads 1e308 and not inf.
        .map(|r| {
            let v = glam::DVec3::from_slice(r);
            let m = v.abs().max_element();
            if v.is_nan() {
                f64::NAN
            } else if m == 0.0 || m.is_infinite() {
                m
            } else {
                m * (v / m).length()
            }
        })
        .enumerate()
        .find(|(_, angle)| angle.is_nan() || *angle > MAX_JOINT_ANGLE)?;
    Some(format!(
        "joint {joint} turns {angle:.3e} rad, more than two turns ({MAX_JOINT_ANGLE:.2}): axis-angle numbers are radians"
    ))
}

/// Why no hand could have this wrist position (metres, world), if so: more than
/// [`MAX_WRIST_M`] from `from` (named `what`) on some axis.
pub(crate) fn wrist_out_of_range(wrist: glam::DVec3, from: glam::DVec3, what: &str) -> Option<String> {
    let offset = wrist - from;
    (offset.is_nan() || offset.abs().max_element() > MAX_WRIST_M).then(|| {
        format!(
            "{:?} is more than {MAX_WRIST_M} m from {what} (metres)",
            wrist.to_array()
        )
    })
}

/// Why a motion (a sequence's, a demonstration's) is none a goals file could give, if so:
/// a frame rate outside (0, [`MAX_FPS`]], object states off their joints' limits, or a
/// hand that is not finite, turns a joint more than twice or is more than 100 m from the
/// object. `hand_key` names the hand's arrays in the message.
pub(crate) fn motion_out_of_range(
    object: &ArticulatedObject,
    states: &[ObjectState],
    hands: &[HandParams],
    fps: f64,
    hand_key: &str,
) -> Option<String> {
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
        return Some(format!(
            "`fps` is {fps:e}; a frame rate is more than 0 and no more than {MAX_FPS}"
        ));
    }
    if let Err(e) = object.check_states(states) {
        return Some(format!("the object states: {e}"));
    }
    hands
        .iter()
        .zip(states)
        .enumerate()
        .find_map(|(frame, (params, state))| {
            let problem = if params.is_finite() {
                pose_out_of_range(&params.pose)
                    .or_else(|| wrist_out_of_range(params.wrist, state.world_from_root.translation, "the object"))
            } else {
                Some("holds a number that is not finite".into())
            };
            problem.map(|message| format!("`{hand_key}`, frame {frame}: {message}"))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("pose.json");
        std::fs::write(&path, text).unwrap();
        (dir, path)
    }

    #[test]
    fn reads_a_pose() {
        let pose: Vec<String> = (0..48).map(|i| format!("{}", i as f64 * 0.01)).collect();
        let (_d, path) = write(&format!(
            "{{\"pose\": [{}], \"wrist\": [0.1, 0.2, 0.3]}}",
            pose.join(", ")
        ));
        let p = read_pose_file(&path).unwrap();
        assert_eq!(p.pose[47], 47.0 * 0.01, "numbers read back exactly");
        assert_eq!(p.wrist.z, 0.3);
    }

    #[test]
    fn hands_no_hand_could_have_are_refused() {
        let mut pose = vec!["0".to_string(); 48];
        pose[4] = "90".into();
        let (_d, path) = write(&format!("{{\"pose\": [{}], \"wrist\": [0, 0, 0]}}", pose.join(",")));
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(err.contains("pose.json: pose: joint 1 turns 9.000e1 rad"), "{err}");
        let zeros = vec!["0"; 48].join(",");
        let (_d, path) = write(&format!("{{\"pose\": [{zeros}], \"wrist\": [0, 1e300, 0]}}"));
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(err.contains("pose.json: wrist:"), "{err}");
    }

    #[test]
    fn wrong_length_names_the_line() {
        let (_d, path) = write("{\n  \"pose\": [0.0, 1.0],\n  \"wrist\": [0, 0, 0]\n}");
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(err.contains("pose.json: line 2"), "{err}");
        assert!(err.contains("48"), "{err}");
    }

    #[test]
    fn a_wrong_type_names_the_line_and_the_key() {
        let (_d, path) = write("{\n  \"pose\": [0.0, \"x\"],\n  \"wrist\": [0, 0, 0]\n}");
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(
            err.contains("pose.json: line 2 column 19, pose[1]: invalid type"),
            "{err}"
        );
    }

    #[test]
    fn syntax_errors_and_trailing_text_name_the_line_and_column() {
        let zeros = vec!["0"; 48].join(",");
        for (text, needle) in [
            (
                format!("{{\"pose\": [{zeros}], \"wrist\": [0, 0, 0]}} x"),
                "line 1 column ",
            ),
            (
                "{\"pose\": [0,], \"wrist\": [0, 0, 0]}".to_string(),
                "line 1 column 13: trailing comma",
            ),
            (
                "{\"pose\": [0".to_string(),
                "line 1 column 11: EOF while parsing a list",
            ),
        ] {
            let (_d, path) = write(&text);
            let err = read_pose_file(&path).unwrap_err().to_string();
            assert!(err.contains(needle) && !err.contains('?'), "{text}: {err}");
        }
    }

    #[test]
    fn unknown_keys_are_refused() {
        let zeros = vec!["0"; 48].join(",");
        let (_d, path) = write(&format!("{{\"pose\": [{zeros}], \"wrist\": [0,0,0], \"betas\": []}}"));
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(err.contains("betas"), "{err}");
    }
}

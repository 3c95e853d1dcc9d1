use std::path::Path;

use cams_core::hand::HandParams;

use crate::Error;

/// Reads a hand pose from JSON: `{"pose": [48 numbers], "wrist": [x, y, z]}` (MANO's
/// axis-angle numbers in radians, joint 0 = global orientation; the wrist position in
/// metres). Errors name the line and column.
pub fn read_pose_file(path: &Path) -> Result<HandParams, Error> {
    let text = Error::read_text(path)?;
    let params: HandParams = serde_json::from_str(&text).map_err(|e| {
        let message = e.to_string();
        // serde_json appends " at line L column C"; move the place to the front.
        let message = message.split(" at line ").next().unwrap_or(&message).to_string();
        Error::invalid(path, format!("line {} column {}", e.line(), e.column()), message)
    })?;
    if !params.is_finite() {
        return Err(Error::invalid(path, "pose", "numbers must be finite"));
    }
    Ok(params)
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
    fn wrong_length_names_the_line() {
        let (_d, path) = write("{\n  \"pose\": [0.0, 1.0],\n  \"wrist\": [0, 0, 0]\n}");
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(err.contains("pose.json: line 2"), "{err}");
        assert!(err.contains("48"), "{err}");
    }

    #[test]
    fn unknown_keys_are_refused() {
        let zeros = vec!["0"; 48].join(",");
        let (_d, path) = write(&format!("{{\"pose\": [{zeros}], \"wrist\": [0,0,0], \"betas\": []}}"));
        let err = read_pose_file(&path).unwrap_err().to_string();
        assert!(err.contains("betas"), "{err}");
    }
}

//! Turning user-given inputs (files, directories, glob patterns) into a sorted list of shards.

use std::path::{Path, PathBuf};

use crate::error::{Result, SceneError};

/// Expands each input: an existing file is taken as is; a directory contributes its regular
/// files (not recursive, hidden files excluded, sorted); anything else is a glob pattern
/// (`data/training.tfrecord-*`). An input that matches nothing is an error, so a typo never
/// turns into an empty data set.
pub fn expand<P: AsRef<Path>>(inputs: &[P]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        let input = input.as_ref();
        if input.is_file() {
            out.push(input.to_path_buf());
        } else if input.is_dir() {
            let mut files = Vec::new();
            let entries = std::fs::read_dir(input).map_err(|e| SceneError::io(input, e))?;
            for entry in entries {
                let entry = entry.map_err(|e| SceneError::io(input, e))?;
                let path = entry.path();
                let hidden = entry.file_name().to_string_lossy().starts_with('.');
                if path.is_file() && !hidden {
                    files.push(path);
                }
            }
            if files.is_empty() {
                return Err(SceneError::NoInputs {
                    pattern: format!("{} (directory has no files)", input.display()),
                });
            }
            files.sort();
            out.extend(files);
        } else {
            let pattern = input.to_string_lossy();
            let paths = glob::glob(&pattern).map_err(|e| SceneError::NoInputs {
                pattern: format!("{pattern} (bad pattern: {e})"),
            })?;
            let mut files: Vec<PathBuf> = paths
                .filter_map(|p| p.ok())
                .filter(|p| p.is_file())
                .collect();
            if files.is_empty() {
                return Err(SceneError::NoInputs {
                    pattern: pattern.into_owned(),
                });
            }
            files.sort();
            out.extend(files);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_dirs_and_globs() {
        let dir = std::env::temp_dir().join(format!("scene-inputs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for name in ["b.tfrecord-00001", "a.tfrecord-00000", ".hidden"] {
            std::fs::write(dir.join(name), b"x").unwrap();
        }
        let from_dir = expand(&[&dir]).unwrap();
        assert_eq!(from_dir.len(), 2);
        assert!(from_dir[0].ends_with("a.tfrecord-00000"));
        let from_glob = expand(&[dir.join("b.*")]).unwrap();
        assert_eq!(from_glob.len(), 1);
        let file = expand(&[dir.join("a.tfrecord-00000")]).unwrap();
        assert_eq!(file.len(), 1);
        assert!(matches!(
            expand(&[dir.join("nothing-*")]),
            Err(SceneError::NoInputs { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! Output files: written atomically (a temporary name in the same folder, then a rename), so a
//! crash never leaves a half-written file under the final name (docs/DESIGN.md, conventions);
//! and what a run may write, checked before it starts: never one of its inputs
//! ([`refuse_inputs`]), and one run a folder ([`claim_run_folder`]).

use std::path::{Path, PathBuf};

/// Write `bytes` to `path` atomically, creating the parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = dir {
        std::fs::create_dir_all(dir)?;
    }
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other(format!("{} names no file", path.display())))?;
    let tmp = path.with_file_name(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Serialize `value` as pretty JSON (with a trailing newline) and write it atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> std::io::Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// A CSV file written a row at a time: the header first, each row flushed as it is written,
/// so a crash keeps every row measured so far.
pub struct CsvWriter {
    file: std::io::BufWriter<std::fs::File>,
    columns: usize,
}

impl CsvWriter {
    /// Create (or truncate) `path` and write the header.
    pub fn create(path: &Path, header: &[&str]) -> std::io::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut w = Self {
            file: std::io::BufWriter::new(std::fs::File::create(path)?),
            columns: header.len(),
        };
        w.line(&header.join(","))?;
        Ok(w)
    }

    fn line(&mut self, text: &str) -> std::io::Result<()> {
        use std::io::Write;
        writeln!(self.file, "{text}")?;
        self.file.flush()
    }

    /// Write a row of cells (already formatted); the count must match the header.
    pub fn row(&mut self, cells: &[String]) -> std::io::Result<()> {
        assert_eq!(cells.len(), self.columns, "CSV row width");
        self.line(&cells.join(","))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_creates_folders_and_replaces() {
        let dir = std::env::temp_dir().join(format!("sandhom-out-{}", std::process::id()));
        let path = dir.join("a/b/x.json");
        write_json(&path, &serde_json::json!({"k": 1})).unwrap();
        write_atomic(&path, b"2").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"2");
        let leftovers = std::fs::read_dir(path.parent().unwrap()).unwrap().count();
        assert_eq!(leftovers, 1);
        std::fs::remove_dir_all(dir).unwrap();
    }
}

/// Why a run may not write where it was told to (input errors: exit 2).
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(
        "{output} is an input of this run ({what}): writing it would destroy the input; give another path"
    )]
    IsInput { output: PathBuf, what: &'static str },
    #[error(
        "{dir} holds an earlier run ({file}); give --overwrite to replace that run, or another --out"
    )]
    Occupied { dir: PathBuf, file: String },
    #[error("{dir}: cannot clear the earlier run's {file}: {cause}")]
    Clear {
        dir: PathBuf,
        file: String,
        cause: std::io::Error,
    },
}

/// Whether `a` and `b` name the same existing file (or folder).
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Refuse to write any of `outputs` that is one of `inputs` (each with what it is: "the
/// scene", "the material card"), as the same file by any path.
pub fn refuse_inputs(
    outputs: &[&Path],
    inputs: &[(&Path, &'static str)],
) -> Result<(), OutputError> {
    for out in outputs {
        for (input, what) in inputs {
            if same_file(out, input) {
                return Err(OutputError::IsInput {
                    output: out.to_path_buf(),
                    what,
                });
            }
        }
    }
    Ok(())
}

/// Make `dir` the folder of one run that writes `files` (names in it; a folder name counts
/// too): a `dir` holding any of them from an earlier run is refused, unless `overwrite`, in
/// which case they are removed first (`summary.json` before the rest, so no summary of the
/// old run is ever beside a new series). Other files in `dir` are left alone.
pub fn claim_run_folder(dir: &Path, files: &[&str], overwrite: bool) -> Result<(), OutputError> {
    let mut held: Vec<&str> = files
        .iter()
        .copied()
        .filter(|f| dir.join(f).exists())
        .collect();
    if held.is_empty() {
        return Ok(());
    }
    if !overwrite {
        return Err(OutputError::Occupied {
            dir: dir.to_owned(),
            file: held[0].to_owned(),
        });
    }
    held.sort_by_key(|f| *f != "summary.json");
    for f in held {
        let path = dir.join(f);
        let removed = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(|cause| OutputError::Clear {
            dir: dir.to_owned(),
            file: f.to_owned(),
            cause,
        })?;
    }
    Ok(())
}

//! File-format edges: atomic writes, VTU output for ParaView, CSV time series.

pub mod vtu;

use serde::de::DeserializeOwned;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Write a file through a closure into a temporary file beside `path`, then rename it into
/// place: readers never see a half-written file, and a failure leaves the old file intact.
pub fn write_atomic<F>(path: &Path, body: F) -> std::io::Result<()>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)?;
        }
    }
    let tmp = temp_path(path);
    let result = (|| {
        let f = std::fs::File::create(&tmp)?;
        let mut w = BufWriter::new(f);
        body(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Write a string atomically.
pub fn write_string_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    // unique per call: two threads of one process may write the same file (the last rename
    // wins, and a reader sees one whole file or the other)
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    path.with_file_name(format!(".{name}.tmp-{}-{k}", std::process::id()))
}

/// Errors reading a user's input file (specs, lump files): each names the file and, for bad
/// values, the field.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// Cannot read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// file
        file: PathBuf,
        /// cause
        source: std::io::Error,
    },
    /// TOML syntax or schema (the message carries line and column).
    #[error("{file}: {message}")]
    Parse {
        /// file
        file: PathBuf,
        /// message
        message: String,
    },
    /// A field has a bad value.
    #[error("{file}: {field}: {why}")]
    Field {
        /// file
        file: PathBuf,
        /// dotted field path
        field: String,
        /// what is wrong
        why: String,
    },
}

impl FileError {
    /// A bad field.
    pub fn field(file: &Path, field: impl Into<String>, why: impl Into<String>) -> Self {
        Self::Field {
            file: file.into(),
            field: field.into(),
            why: why.into(),
        }
    }
}

/// Read a TOML file into `T`, naming the file in every error.
pub fn read_toml<T: DeserializeOwned>(path: &Path) -> Result<T, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::Io {
        file: path.into(),
        source: e,
    })?;
    parse_toml(&text, path)
}

/// Parse TOML text into `T`, naming `path` in errors.
pub fn parse_toml<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, FileError> {
    toml::from_str(text).map_err(|e| FileError::Parse {
        file: path.into(),
        message: e.to_string(),
    })
}

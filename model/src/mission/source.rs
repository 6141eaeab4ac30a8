//! The text of a mission file.

use std::path::Path;

use super::error::{MissionError, Problem};

/// The file at `path` as UTF-8 text; `origin` names it in errors. A file that is not
/// UTF-8 is a problem of the file (naming the first invalid byte), not an I/O error.
pub(crate) fn read_text(path: &Path, origin: &str) -> Result<String, MissionError> {
    let bytes = std::fs::read(path).map_err(|source| MissionError::Io {
        path: origin.to_string(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|e| {
        MissionError::Invalid(vec![Problem {
            origin: origin.to_string(),
            line: None,
            entry: String::new(),
            message: format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        }])
    })
}

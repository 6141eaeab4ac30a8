//! The text of a mission file.

use std::path::Path;

use super::error::{MissionError, Problem};

/// The file at `path` as UTF-8 text; `origin` names it in errors. A file that is not
/// UTF-8 is a problem of the file (naming the first invalid byte), not an I/O error.
pub(crate) fn read_text(path: &Path, origin: &str) -> Result<String, MissionError> {
    use std::io::Read;
    let io = |source| MissionError::Io {
        path: origin.to_string(),
        source,
    };
    // A file past the size limit is refused before it is read (a pipe is read no
    // further than the limit).
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_file() {
        super::limits::check_file_size(meta.len(), origin)?;
    }
    let mut bytes = Vec::new();
    file.take(super::limits::MAX_MISSION_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    super::limits::check_file_size(bytes.len() as u64, origin)?;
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

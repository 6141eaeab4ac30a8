//! The loader of missions that may use the extension keys of [`crate::ext`].

use std::path::Path;

use super::error::MissionError;
use super::parse::{document, parse_doc};
use super::reader::Reader;
use super::source::read_text;
use super::Mission;
use crate::ext::{parse::read, Extensions};

/// Read, parse and validate a mission file that may use extension keys; for a base
/// file the extensions are [`Extensions::none`] and the mission is what [`super::load`]
/// gives.
pub fn load_extended(path: &Path) -> Result<(Mission, Extensions), MissionError> {
    let origin = path.display().to_string();
    parse_extended_str(&read_text(path, &origin)?, &origin)
}

/// [`load_extended`] on text; `origin` names it in errors.
pub fn parse_extended_str(text: &str, origin: &str) -> Result<(Mission, Extensions), MissionError> {
    super::limits::check_file_size(text.len() as u64, origin)?;
    let doc = document(text, origin)?;
    let mut rd = Reader::new(origin, text);
    rd.extended = true;
    let mission = parse_doc(&doc, &mut rd, origin);
    if !rd.problems.is_empty() {
        return Err(MissionError::Invalid(rd.problems));
    }
    super::limits::check_state_space(&mission, origin)?;
    let ext = read(&doc, &mut rd, &mission);
    if rd.problems.is_empty() {
        Ok((mission, ext))
    } else {
        Err(MissionError::Invalid(rd.problems))
    }
}

//! The loader of missions that may use the extension keys of [`crate::ext`].

use std::path::Path;

use super::error::MissionError;
use super::parse::{document, parse_doc};
use super::reader::Reader;
use super::source::Source;
use super::Mission;
use crate::ext::{parse::read, Extensions};

/// Read, parse and validate a mission file that may use extension keys; for a base
/// file the extensions are [`Extensions::none`] and the mission is what [`super::load`]
/// gives.
pub fn load_extended(path: &Path) -> Result<(Mission, Extensions), MissionError> {
    let origin = path.display().to_string();
    let source = Source::open(path, &origin)?;
    // As `parse_extended_str`, with the fast path on the file's bytes (mapped).
    let (m, ext) = match super::fast::parse_bytes(source.bytes(), &origin) {
        Some(m) => {
            let ext = Extensions::none(&m);
            (m, ext)
        }
        None => parse_extended_str_full(&source.into_text(&origin)?, &origin)?,
    };
    super::limits::check_state_space(&m, &origin)?;
    Ok((m, ext))
}

/// [`load_extended`] on text; `origin` names it in errors.
pub fn parse_extended_str(text: &str, origin: &str) -> Result<(Mission, Extensions), MissionError> {
    // The fast path accepts only base files (it gives up on any extension key), whose
    // extensions are the neutral ones.
    let (m, ext) = match super::fast::parse(text, origin) {
        Some(m) => {
            let ext = Extensions::none(&m);
            (m, ext)
        }
        None => parse_extended_str_full(text, origin)?,
    };
    super::limits::check_state_space(&m, origin)?;
    Ok((m, ext))
}

/// [`parse_extended_str`] without the fast path (the reference it is tested against).
#[doc(hidden)]
pub fn parse_extended_str_full(
    text: &str,
    origin: &str,
) -> Result<(Mission, Extensions), MissionError> {
    let doc = document(text, origin)?;
    let mut rd = Reader::new(origin, text);
    rd.extended = true;
    let mission = parse_doc(&doc, &mut rd, origin);
    if !rd.problems.is_empty() {
        return Err(MissionError::Invalid(rd.problems));
    }
    let ext = read(&doc, &mut rd, &mission);
    if rd.problems.is_empty() {
        Ok((mission, ext))
    } else {
        Err(MissionError::Invalid(rd.problems))
    }
}

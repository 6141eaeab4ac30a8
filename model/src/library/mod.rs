//! The policy library (docs/regions.md): a versioned, checksummed blob holding the
//! decision tables in force, laid out so the controller reads them in place (shared
//! memory, zero copy) after one validation pass.
//!
//! - [`LibraryBuilder`] writes a blob (into a `Vec` or straight into a caller's buffer).
//! - [`LibraryView::parse`] validates a blob completely and never panics on bad input;
//!   [`LibraryView::table_for_position`] / [`LibraryView::table_for_activity`] and
//!   [`TableView::decide`] then read it where it lies.
//! - [`file`] saves and loads libraries on disk (postcard metadata, atomic writes).
//!
//! The byte layout is documented in README.md beside this file and fixed in [`layout`].

pub mod builder;
pub mod checksum;
pub mod error;
pub mod file;
pub mod layout;
pub mod view;

#[cfg(test)]
mod tests;

pub use builder::{restamp_epoch, LibraryBuilder, LibraryMeta, TableSpec};
pub use error::LibraryError;
pub use layout::{FORMAT_VERSION, MAGIC, TABLE_ALIGN};
pub use view::{LibraryHeader, LibraryMode, LibraryView, TableView};

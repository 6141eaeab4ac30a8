//! Reading what a run leaves behind and what a running set publishes, for the
//! operator's commands (`rover report`, `rover export`, `rover logs`, `rover top`).

pub mod events;
pub mod logs;
pub mod mcap_export;
pub mod run_dir;
pub mod sets;
pub mod tail;
pub mod timeline;

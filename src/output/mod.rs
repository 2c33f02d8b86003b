//! A campaign's files and the terminal: the output folder and its lock (`outdir`),
//! `manifest.json`, `summary.json` with scoring, the results tables, joining shards
//! (`merge`), time stamps and terminal lines.
//!
//! May use: rt, plan, analysis.

pub mod csvrow;
pub mod decimal;
pub mod inputs;
pub mod manifest;
pub mod merge;
pub mod outdir;
pub mod results;
pub mod runlog;
pub mod stamp;
pub mod summary;
pub mod table;
pub mod terminal;

//! The campaign report: `report.md` and a self-contained `report.html` (images embedded) in
//! the out folder, with the figures in `plots/` as SVG and PNG. Made from the folder's own
//! files (manifest, summary, frequency response, run logs) at the end of a campaign and by
//! `hivc-bench report DIR`; `hivc-bench compare A B` reports two campaigns cell by cell.
//!
//! May use: rt, plan, output, analysis.

pub mod bode;
pub mod campaign;
pub mod compare;
pub mod doc;
#[cfg(test)]
mod figure_tests;
pub mod make;
pub mod plots;
pub mod timeplot;

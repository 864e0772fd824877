//! `tcs report DIR`: draws the folder with [`tcs_report::report`] and says
//! what it wrote.

use std::path::Path;

/// Draws `dir`'s report and prints where it went; exit 0.
pub fn run(dir: &Path) -> anyhow::Result<i32> {
    let w = tcs_report::report(dir)?;
    outln!("wrote {} ({} figures, SVG and PNG in {})", w.html.display(), w.figures, w.figures_dir.display());
    Ok(crate::exit::OK)
}

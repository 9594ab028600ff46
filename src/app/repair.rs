//! `gearbox-sim repair`: complete the files of a cut bag (see `crate::record::repair`).

use anyhow::Result;
use std::path::Path;

pub(super) fn repair(bag: &Path) -> Result<()> {
    print!("{}", crate::record::repair(bag)?);
    Ok(())
}

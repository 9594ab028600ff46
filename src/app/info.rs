//! `gearbox-sim info`: a bag's summary, like `ros2 bag info`.

use anyhow::Result;
use std::path::Path;

pub(super) fn bag_info(dir: &Path, json: bool) -> Result<()> {
    let info = crate::record::info(dir)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print!("{info}");
    }
    Ok(())
}

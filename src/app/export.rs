//! `gearbox-sim export BAG --parquet OUT`: the bag's signals as Parquet tables.

use anyhow::Result;
use std::path::Path;

pub(super) fn export(bag: &Path, out: &Path) -> Result<()> {
    let r = crate::export::export_parquet(bag, out)?;
    if r.torque_from_scenario {
        eprintln!(
            "note: no carrier_torque_n_m column: the recorded scenario sets the torque, and its timeline is not a recorded topic"
        );
    }
    for (path, rows) in &r.files {
        println!("{} ({rows} rows)", path.display());
    }
    for (path, d) in &r.damaged {
        eprintln!("skipped: {} {d}: its messages are not exported", path.display());
    }
    for (topic, ty) in &r.skipped {
        eprintln!("not exported: {topic} ({ty}): no table for this type yet");
    }
    Ok(())
}

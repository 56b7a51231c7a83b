//! `pbf-server recover`: an unfinished recording rewritten into a finished one.

use std::path::PathBuf;

use anyhow::{Context as _, Result};

#[derive(clap::Args)]
pub(crate) struct RecoverArgs {
    /// The unfinished recording.
    broken: PathBuf,
    /// Where to write the finished one (must not exist).
    fixed: PathBuf,
}

/// Runs `recover`: the unfinished recording `broken` rewritten as the finished `fixed`.
pub(crate) fn recover(args: RecoverArgs) -> Result<()> {
    let report = pbf_record::recover::recover(&args.broken, &args.fixed).with_context(|| {
        format!(
            "cannot recover {} into {}",
            args.broken.display(),
            args.fixed.display()
        )
    })?;
    println!(
        "recovered {} frames ({} messages) into {}{}",
        report.frames,
        report.messages,
        args.fixed.display(),
        if report.truncated {
            "; the source ended in an incomplete record after its last flush"
        } else {
            ""
        }
    );
    Ok(())
}

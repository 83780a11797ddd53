//! `dfac timing` (being written).

/// Arguments of `dfac timing`.
#[derive(clap::Args, Debug)]
pub struct TimingArgs {}

/// Run the timing study.
pub fn run(_args: &TimingArgs) -> anyhow::Result<()> {
    anyhow::bail!("dfac timing is not available in this build")
}

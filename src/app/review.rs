//! `untether review DIR`: opens the dataset, loads the theme and keymap named on the command line (or
//! the user's files), then hands plain values to `review::run::run`. No terminal work here.

use crate::cli::ReviewArgs;
use crate::dataset::read::Dataset;

pub fn run_review(args: ReviewArgs) -> anyhow::Result<i32> {
    // An edit interrupted beside the dataset is finished first; said on stderr (it stays there after
    // the screen closes) and among the review's warnings.
    let recovered = crate::dataset::swap::recover_swap(&args.dir)?;
    if let Some(m) = &recovered {
        eprintln!("untether: {m}");
    }
    let ds = Dataset::open(&args.dir).map_err(|e| anyhow::anyhow!("{e}"))?;
    let cfg_dir = crate::config::config_dir();
    let theme = crate::ui::theme::load_theme(args.theme.as_deref(), cfg_dir.as_deref())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let keymap = crate::keymap::load_keymap(args.keymap.as_deref(), cfg_dir.as_deref())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let warnings = [theme.warning, keymap.warning]
        .into_iter()
        .flatten()
        .map(|w| w.to_string())
        .chain(recovered)
        .collect();
    crate::review::run::run(
        ds,
        &args.dir,
        args.out.as_deref(),
        keymap.value,
        theme.value,
        warnings,
    )
}

//! `untether dataset info|check|delete|transcode`: the dataset tools' dispatch, output and exit codes.
//! The work itself is in `dataset`; nothing here reads or writes a dataset file directly.

use crate::cli::DatasetCommand;

pub fn run_dataset(cmd: DatasetCommand) -> anyhow::Result<i32> {
    match cmd {
        DatasetCommand::Check { dir, json } => crate::dataset::check::run_cli(&dir, json),
        DatasetCommand::Info { dir, json } => crate::dataset::info::run_info(&dir, json),
        DatasetCommand::Delete { dir, episodes, out } => {
            crate::dataset::delete::run_delete(&dir, &episodes, out.as_deref())
        }
        DatasetCommand::Transcode { dir } => {
            let n = crate::dataset::video::transcode_dataset(&dir, &mut |_| {})?;
            println!("{}: {n} video files re-encoded to AV1", dir.display());
            Ok(0)
        }
    }
}

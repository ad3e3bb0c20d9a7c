//! `--shard I/N` on the batch commands, the scheduler's environment when it is absent, and the
//! files a shard writes: atomically (a temporary file in the same folder, fsync, rename), so that
//! a node that dies mid-shard leaves no half file, and a rerun of a finished shard is a no-op.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use scene::shard::{Shard, ShardSource};

/// The `--shard` flag of a batch command.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ShardArgs {
    /// Run only part I of N (0-based, e.g. 2/8) of the inputs: files in contiguous blocks, or
    /// records round-robin when there are fewer files than shards. Without it, a SLURM job
    /// array task (SLURM_ARRAY_TASK_ID/COUNT) or a Kubernetes Indexed Job pod
    /// (JOB_COMPLETION_INDEX with REDMOTION_SHARD_COUNT) runs its own part; `--shard 0/1` runs
    /// everything even there.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
}

impl ShardArgs {
    /// The shard to run, said on stderr when the command is sharded, so that every task's log
    /// names its part.
    pub fn resolve(&self, command: &str) -> Result<Shard> {
        let (shard, source) = Shard::resolve(self.shard)?;
        if !shard.is_whole() {
            eprintln!("{command}: shard {shard} (from {source})");
        } else if source == ShardSource::Flag {
            tracing::info!("{command}: --shard {shard}, the whole input");
        }
        Ok(shard)
    }
}

/// A finished shard's output: rerunning the shard only says so and succeeds (safe retries).
pub fn already_done(command: &str, shard: Shard, output: &Path) -> bool {
    if shard.is_whole() || !output.exists() {
        return false;
    }
    eprintln!(
        "{command}: shard {shard} already done ({} exists); nothing to do (delete it to redo the shard)",
        output.display()
    );
    true
}

/// The temporary name of `path` while it is written: hidden, in the same folder (so that the
/// rename is atomic), with the same extensions (so that writers that go by the extension still
/// pick the right format).
pub fn temporary_path(path: &Path) -> PathBuf {
    scene::shard::rename_keeping_extensions(path, |stem, ext| {
        format!(".{stem}.partial-{}{ext}", std::process::id())
    })
}

/// Writes `path` through `write` on a temporary path, then [`commit`]s it. On any error the
/// temporary file is removed and `path` is untouched.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temporary_path(path);
    let done = write(&tmp).and_then(|()| commit(&tmp, path));
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done
}

/// Makes the finished temporary file `tmp` durable and gives it its name `path` (an atomic
/// rename in one folder): readers see the whole file or none.
pub fn commit(tmp: &Path, path: &Path) -> Result<()> {
    File::open(tmp)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("syncing {}", tmp.display()))?;
    std::fs::rename(tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        // The rename itself is durable only once the folder is synced.
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// [`write_atomically`] of bytes.
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |tmp| {
        let mut f = File::create(tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_keep_the_extensions() {
        assert_eq!(
            temporary_path(Path::new("out/p-00001-of-00002.tar.gz")),
            PathBuf::from(format!(
                "out/.p-00001-of-00002.partial-{}.tar.gz",
                std::process::id()
            ))
        );
    }

    #[test]
    fn a_failed_write_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("rm-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.state");
        let err = write_atomically(&path, |tmp| {
            std::fs::write(tmp, b"half")?;
            anyhow::bail!("the node died")
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        write_bytes_atomically(&path, b"whole").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"whole");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

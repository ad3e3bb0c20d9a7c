//! `redmotion merge-submission`: the upload of a sharded `predict`. WOMD shards (`.binproto` or
//! `.tar.gz`) become one `.tar.gz` whose regular-file members are
//! `motion_submission.binproto-0000I-of-0000N`, one per shard, all with one header; AV2 parquet
//! shards are concatenated into one parquet.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use metrics::submission::womd_file::{SubmissionHeader, read_submission, write_tar_gz_members};
use predict::submission::SubmissionFormat;
use prost::Message;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The shards' submissions (`predict --shard` outputs), in any order: packed in name order,
    /// which is shard order for `predict`'s names.
    #[arg(required = true, num_args = 1..)]
    pub shards: Vec<PathBuf>,
    /// The upload: `.tar.gz` (WOMD) or `.parquet` (AV2).
    #[arg(long)]
    pub out: PathBuf,
    /// Also validate the union against this ground truth (WOMD Scenario shards: files,
    /// directories, globs) before writing, as `validate-submission` does.
    #[arg(long, num_args = 1..)]
    pub scenarios: Vec<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let mut shards = args.shards.clone();
    shards.sort();
    shards.dedup();
    let text = match SubmissionFormat::from_path(&args.out)? {
        SubmissionFormat::WomdTarGz => merge_womd(&shards, &args.out, &args.scenarios)?,
        SubmissionFormat::Av2Parquet => {
            if !args.scenarios.is_empty() {
                bail!("--scenarios validates WOMD submissions; AV2 parquet has no validator here");
            }
            merge_av2(&shards, &args.out)?
        }
        SubmissionFormat::WomdBinproto => {
            bail!(
                "{}: the merged WOMD upload is a .tar.gz of the shards (one message per shard)",
                args.out.display()
            )
        }
    };
    crate::output::print(&text)?;
    Ok(())
}

fn merge_womd(shards: &[PathBuf], out: &Path, scenarios: &[PathBuf]) -> Result<String> {
    let config = metrics::MotionMetricsConfig::challenge();
    let n = shards.len();
    let mut members = Vec::with_capacity(n);
    let mut header: Option<(SubmissionHeader, &Path)> = None;
    let mut owner: HashMap<String, &Path> = HashMap::new();
    let mut objects = 0usize;
    for (i, path) in shards.iter().enumerate() {
        let loaded = read_submission(path)?;
        let report = metrics::validate::validate_without_ground_truth(
            &config,
            &loaded.submission,
            &loaded.shards_with_other_header,
        );
        if let Some(first) = report.errors().next() {
            bail!(
                "{}: {} error(s) in this shard (see `redmotion validate-submission`), first: {first}",
                path.display(),
                report.error_count()
            );
        }
        let h = SubmissionHeader::from_submission(&loaded.submission);
        match &header {
            None => header = Some((h, path)),
            Some((first, first_path)) if *first != h => bail!(
                "{} has another header than {}: the shards of one upload share one header \
                 (same --account, --method, --author, --affiliation and network)",
                path.display(),
                first_path.display()
            ),
            Some(_) => {}
        }
        for entry in &loaded.submission.scenario_predictions {
            let sid = entry.scenario_id.clone().unwrap_or_default();
            if let Some(other) = owner.insert(sid.clone(), path) {
                bail!(
                    "scenario {sid} is in {} and in {}: the shards overlap",
                    other.display(),
                    path.display()
                );
            }
        }
        objects += report.objects_in_submission;
        let name = format!("motion_submission.binproto-{i:05}-of-{n:05}");
        members.push((name, loaded.submission.encode_to_vec()));
    }
    let mut validated = String::new();
    crate::sharding::write_atomically(out, |tmp| {
        write_tar_gz_members(tmp, &members)?;
        if !scenarios.is_empty() {
            let report = metrics::validate_submission(scenarios, tmp, &config)?;
            if !report.is_valid() {
                bail!(
                    "the merged submission fails validation against the ground truth:\n{}",
                    report.to_text()
                );
            }
            validated = "validator (against the ground truth): no errors\n".into();
        }
        Ok(())
    })
    .with_context(|| format!("writing {}", out.display()))?;
    Ok(format!(
        "wrote {} ({} shards, {} scenarios, {} objects)\n{validated}",
        out.display(),
        n,
        owner.len(),
        objects
    ))
}

fn merge_av2(shards: &[PathBuf], out: &Path) -> Result<String> {
    use metrics::submission::av2_parquet::{read_av2_submission, write_av2_submission};
    let mut rows = Vec::new();
    let mut owner: HashMap<String, &Path> = HashMap::new();
    for path in shards {
        let part = read_av2_submission(path)?;
        let here: std::collections::BTreeSet<&str> =
            part.iter().map(|r| r.scenario_id.as_str()).collect();
        for sid in here {
            if let Some(other) = owner.insert(sid.to_string(), path) {
                bail!(
                    "scenario {sid} is in {} and in {}: the shards overlap",
                    other.display(),
                    path.display()
                );
            }
        }
        rows.extend(part);
    }
    crate::sharding::write_atomically(out, |tmp| Ok(write_av2_submission(tmp, &rows)?))
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(format!(
        "wrote {} ({} shards, {} scenarios, {} rows)\n",
        out.display(),
        shards.len(),
        owner.len(),
        rows.len()
    ))
}

//! `redmotion predict`: a challenge submission from a trained (or imported) network, in world
//! coordinates: WOMD `.binproto`/`.tar.gz` for WOMD data, AV2 parquet for AV2 data. WOMD
//! submissions are checked by the validator before the command succeeds.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use metrics::submission::womd_file::SubmissionHeader;
use metrics::validate::ScenarioRequirements;
use predict::submission::{SubmissionFormat, write_submission};

use crate::predictors::{NetworkArgs, count_scenes, for_each_chunk};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Output: `.binproto` / `.tar.gz` (WOMD) or `.parquet` (AV2).
    #[arg(long)]
    pub out: PathBuf,
    /// Submission header: the e-mail of your WOMD challenge account (required by the server).
    #[arg(long)]
    pub account: Option<String>,
    /// Submission header: unique method name.
    #[arg(long, default_value = "redmotion")]
    pub method: String,
    /// Submission header: authors (repeatable).
    #[arg(long)]
    pub author: Vec<String>,
    /// Submission header: affiliation (required by the server).
    #[arg(long)]
    pub affiliation: Option<String>,
    /// With a shard (see --shard), the shard is added to the output's name
    /// (`p.binproto` -> `p-00001-of-00004.binproto`), a rerun of a shard whose output exists
    /// does nothing, and `redmotion merge-submission` packs the shards into one upload.
    #[command(flatten)]
    pub shard: crate::sharding::ShardArgs,
}

pub fn run(args: Args) -> Result<()> {
    let format = SubmissionFormat::from_path(&args.out)?;
    let shard = args.shard.resolve("predict")?;
    let out = shard.output_path(&args.out);
    if crate::sharding::already_done("predict", shard, &out) {
        return Ok(());
    }
    let config = metrics::MotionMetricsConfig::challenge();
    let predictor = args.network.load()?;
    let inputs = crate::datasets::resolve_shard(&args.network.data, shard)?;
    let is_av2 = inputs
        .iter()
        .all(|i| i.kind == crate::datasets::InputKind::Av2);
    match (format, is_av2) {
        (SubmissionFormat::Av2Parquet, false) => bail!("AV2 parquet output needs AV2 data"),
        (SubmissionFormat::WomdBinproto | SubmissionFormat::WomdTarGz, true) => {
            bail!("WOMD submissions need WOMD data; use a .parquet output for AV2")
        }
        (_, false) if args.account.is_none() || args.affiliation.is_none() => {
            bail!("a WOMD submission needs --account and --affiliation (the server requires them)")
        }
        _ => {}
    }
    let bar = crate::progress::bar(count_scenes(&inputs)?, "predicting");
    // Scenes are needed again only as requirements (tiny); forecasts are kept for the file.
    let mut forecasts = Vec::new();
    let mut requirements = Vec::new();
    let mut av2_scenes = Vec::new();
    for_each_chunk(&inputs, 64, |scenes| {
        let targets = predict::evaluate::benchmark_targets_of(scenes)?;
        forecasts.extend(predictor.predict(scenes, &targets)?);
        requirements.extend(scenes.iter().map(ScenarioRequirements::from_scenario));
        if is_av2 {
            av2_scenes.extend_from_slice(scenes);
        }
        bar.inc(scenes.len() as u64);
        Ok(())
    })?;
    bar.finish_and_clear();
    let header = SubmissionHeader {
        account_name: args.account.clone().unwrap_or_default(),
        unique_method_name: args.method.clone(),
        authors: if args.author.is_empty() {
            vec!["redmotion".into()]
        } else {
            args.author.clone()
        },
        affiliation: args.affiliation.clone().unwrap_or_default(),
        description: format!(
            "{} from {}",
            predictor.name(),
            args.network.checkpoint.display()
        ),
        // Required by the official proto: an integer with a multiplier suffix ("6379K").
        num_model_parameters: metrics::validate::format_parameter_count(
            predictor.num_parameters().unwrap_or(0),
        ),
        ..Default::default()
    };
    // Validated before it takes its name: a shard's output that exists is a finished shard.
    let tmp = crate::sharding::temporary_path(&out);
    let written = write_submission(&tmp, &av2_scenes, &forecasts, &header, &config)
        .with_context(|| format!("writing {}", out.display()))
        .and_then(|_| {
            if is_av2 {
                return Ok(String::new());
            }
            validate_written(&tmp, &out, &config, &requirements, shard)
        });
    let validated =
        match written.and_then(|text| crate::sharding::commit(&tmp, &out).map(|()| text)) {
            Ok(text) => text,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(e);
            }
        };
    let mut text = format!(
        "wrote {} ({} scenes, {} objects) to {}\n",
        match format {
            SubmissionFormat::Av2Parquet => "AV2 submission",
            _ => "WOMD submission",
        },
        forecasts.len(),
        forecasts.iter().map(|f| f.agents.len()).sum::<usize>(),
        out.display()
    );
    if predictor.fallbacks() > 0 {
        text.push_str(&format!(
            "{} objects forecast by the constant-velocity fallback (the network cannot take them)\n",
            predictor.fallbacks()
        ));
    }
    text.push_str(&validated);
    crate::output::print(&text)?;
    Ok(())
}

/// Validates the WOMD submission written at `tmp` (to become `out`) against the scenes it was
/// made from (this shard's, when sharded).
fn validate_written(
    tmp: &std::path::Path,
    out: &std::path::Path,
    config: &metrics::MotionMetricsConfig,
    requirements: &[ScenarioRequirements],
    shard: scene::shard::Shard,
) -> Result<String> {
    let loaded = metrics::submission::womd_file::read_submission(tmp)?;
    let check = if shard.is_whole() {
        metrics::validate::validate
    } else {
        metrics::validate::validate_shard
    };
    let report = check(
        config,
        requirements,
        &loaded.submission,
        &loaded.shards_with_other_header,
    );
    let errors: Vec<String> = report.errors().map(|p| format!("{p:?}")).collect();
    if !errors.is_empty() {
        bail!(
            "the submission for {} fails validation ({} errors), first: {}",
            out.display(),
            errors.len(),
            errors[0]
        );
    }
    Ok("validator: no errors\n".into())
}

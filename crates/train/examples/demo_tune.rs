//! Train a preset on a synthetic train split and validate on a held-out split: the
//! measurement behind the `demo-small` preset (minADE vs constant velocity, agent frame).
//!
//! `cargo run --release -p train --example demo_tune -- OUT TRAIN_SCENES HELDOUT_SCENES [key=value ...]`

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: demo_tune OUT TRAIN_SCENES HELDOUT_SCENES [key=value ...]".into());
    }
    let out = PathBuf::from(&args[0]);
    let n_train: u64 = args[1].parse()?;
    let n_heldout: u64 = args[2].parse()?;
    let config = train::TrainConfig::demo_small().with_overrides(&args[3..])?;
    let world = synth::SynthConfig::default();
    let seed = 2024;
    let data = train::TrainData {
        train: train::DataSource::Synthetic {
            config: world.clone(),
            seed,
            first: 0,
            count: n_train,
        },
        val: Some(train::DataSource::Synthetic {
            config: world,
            seed,
            first: 1_000_000,
            count: n_heldout,
        }),
    };
    let opts = train::RunOptions {
        progress: false,
        ..Default::default()
    };
    let s = train::run(&config, &data, &out, &opts)?;
    println!("{}", serde_json::to_string_pretty(&s)?);
    Ok(())
}

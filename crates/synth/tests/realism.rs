//! The scenes are worth learning from: the tracks to predict mix trajectory types (WOMD
//! classification, private copy in `common`) and a constant-velocity predictor is clearly
//! wrong on a good share of them. Run with `--nocapture` to see the numbers.

mod common;

use common::{TrajectoryType, classify, constant_velocity_errors, targets};
use scene::ObjectType;
use std::collections::BTreeMap;
use synth::{SynthConfig, generate_scenario};

#[test]
fn targets_are_not_constant_velocity() {
    let cfg = SynthConfig::default();
    let mut mix: BTreeMap<TrajectoryType, usize> = BTreeMap::new();
    let mut per_type: BTreeMap<&str, usize> = BTreeMap::new();
    let (mut ade_sum, mut fde_sum, mut n_fde, mut wrong, mut n) =
        (0.0, 0.0, 0usize, 0usize, 0usize);
    let scenes = 40;
    for i in 0..scenes {
        let s = generate_scenario(&cfg, 2024, i).unwrap();
        for t in targets(&s) {
            let ty = classify(t, s.current_time_index).expect("targets have a valid future");
            *mix.entry(ty).or_default() += 1;
            *per_type.entry(t.object_type.name()).or_default() += 1;
            let (ade, fde) = constant_velocity_errors(t, s.current_time_index, 80).unwrap();
            ade_sum += ade;
            n += 1;
            if let Some(f) = fde {
                fde_sum += f;
                n_fde += 1;
                // The 8 s miss threshold of the WOMD metrics at its tightest (3 m lateral).
                if f > 3.0 {
                    wrong += 1;
                }
            }
        }
    }
    let share = |k: usize| 100.0 * k as f64 / n as f64;
    println!("targets: {n} in {scenes} scenes, by agent type {per_type:?}");
    for ty in TrajectoryType::ALL {
        let k = mix.get(&ty).copied().unwrap_or(0);
        println!("  {ty:?}: {k} ({:.1} %)", share(k));
    }
    println!(
        "constant velocity at 8 s: minADE {:.2} m, minFDE {:.2} m, FDE > 3 m on {:.1} % of targets",
        ade_sum / n as f64,
        fde_sum / n_fde as f64,
        100.0 * wrong as f64 / n_fde as f64
    );
    assert!(n >= 3 * scenes as usize, "too few targets: {n}");
    let turns = [
        TrajectoryType::RightTurn,
        TrajectoryType::LeftTurn,
        TrajectoryType::LeftUTurn,
    ]
    .iter()
    .map(|t| mix.get(t).copied().unwrap_or(0))
    .sum::<usize>();
    assert!(
        share(turns) >= 15.0,
        "turns are only {:.1} % of targets",
        share(turns)
    );
    assert!(mix.get(&TrajectoryType::Straight).copied().unwrap_or(0) > 0);
    assert!(
        100.0 * wrong as f64 / n_fde as f64 >= 40.0,
        "constant velocity is right too often"
    );
    assert!(per_type.contains_key(ObjectType::Pedestrian.name()));
}

//! Variant B selections against the reference's captured `torch.topk` outputs (`sel/*`), computed
//! from the reference's packed scenes (README 3.4, 3.7): targets, 48 others, 128 polylines and
//! 24 stop points per step, for the real scene and the 5 synthetic scenes.

use std::path::Path;

use features::b::select::{eval_target_weights, masked_distances, nearest, select_targets};
use features::tensor::TensorFile;

fn pairs(v: &[f32]) -> Vec<[f32; 2]> {
    v.chunks_exact(2).map(|c| [c[0], c[1]]).collect()
}

fn check(packed: &Path, inputs: &Path) {
    let p = TensorFile::read(packed).unwrap();
    let q = TensorFile::read(inputs).unwrap();
    let t = |f: &TensorFile, n: &str| f.tensors.get(n).unwrap_or_else(|| panic!("{n}")).clone();
    let valid = t(&p, "history/agent/valid");
    let valid = valid.as_bool().unwrap();
    let n_agents = 64;
    let now = |j: usize| valid[10 * n_agents + j];
    let role = t(&p, "history/agent/role");
    let role: Vec<[bool; 3]> = role
        .as_bool()
        .unwrap()
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let valid_now: Vec<bool> = (0..n_agents).map(now).collect();
    let targets = select_targets(&eval_target_weights(&role, &valid_now), 8);
    assert_eq!(
        targets,
        t(&q, "sel/target_indices").as_i64().unwrap(),
        "{}",
        packed.display()
    );
    let pos = pairs(t(&p, "history/agent/pos").as_f32().unwrap());
    let map_pos = pairs(t(&p, "map/pos").as_f32().unwrap());
    let map_valid = t(&p, "map/valid");
    let map_valid = map_valid.as_bool().unwrap();
    let first_nodes: Vec<[f32; 2]> = (0..1024).map(|i| map_pos[i * 20]).collect();
    let first_valid: Vec<bool> = (0..1024).map(|i| map_valid[i * 20]).collect();
    let tl_pos = pairs(t(&p, "history/tl_stop/pos").as_f32().unwrap());
    let tl_valid = t(&p, "history/tl_stop/valid");
    let tl_valid = tl_valid.as_bool().unwrap();
    let sel_other = t(&q, "sel/other_indices");
    let sel_map = t(&q, "sel/map_indices");
    let sel_tl = t(&q, "sel/tl_indices");
    for (ti, &a) in targets.iter().enumerate() {
        let a = a as usize;
        let c = pos[10 * n_agents + a];
        let now_pos = &pos[10 * n_agents..11 * n_agents];
        let others = nearest(&masked_distances(now_pos, &valid_now, c, Some(a)), 48);
        assert_eq!(
            others,
            &sel_other.as_i64().unwrap()[ti * 48..(ti + 1) * 48],
            "{} others of target {ti}",
            packed.display()
        );
        let maps = nearest(&masked_distances(&first_nodes, &first_valid, c, None), 128);
        assert_eq!(
            maps,
            &sel_map.as_i64().unwrap()[ti * 128..(ti + 1) * 128],
            "{} map of target {ti}",
            packed.display()
        );
        for k in 0..11 {
            let d = masked_distances(
                &tl_pos[k * 40..(k + 1) * 40],
                &tl_valid[k * 40..(k + 1) * 40],
                c,
                None,
            );
            let off = (ti * 11 + k) * 24;
            assert_eq!(
                nearest(&d, 24),
                &sel_tl.as_i64().unwrap()[off..off + 24],
                "{} tl of target {ti} step {k}",
                packed.display()
            );
        }
    }
}

#[test]
fn selections_match_reference_topk() {
    let real = testdata::require_shared!("fixtures/features/b/motion_data_one_scenario");
    let synth = testdata::require_shared!("fixtures/features/b/synthetic");
    check(
        &real.join("real_0_637f20cafde22ff8.packed.safetensors"),
        &real.join("real_0_637f20cafde22ff8.inputs.safetensors"),
    );
    for (i, id) in [
        "synth0basic00000",
        "synth1sparsefar0",
        "synth2crowded000",
        "synth3tlheavy000",
        "synth4edgecases0",
    ]
    .iter()
    .enumerate()
    {
        check(
            &synth.join(format!("synth_{i}_{id}.packed.safetensors")),
            &synth.join(format!("synth_{i}_{id}.inputs.safetensors")),
        );
    }
}

//! Variant B parity against every fixture file (README 3.8 tolerances):
//! - stage 1: our packing of the input Scenario protos vs `*.packed.safetensors` (BOOL/I64
//!   exact; F32 within abs 1e-6 + rel 1e-6; `agent/dest` excluded: random in the reference and
//!   not computed here);
//! - stage 2: our pre-processing of the reference's packed file vs `*.inputs.safetensors`
//!   (BOOL/I64 exact; F32 within 1e-4 + 1e-5 |b| on valid entries);
//! - stage 1 + 2 end to end from the raw protos vs `*.inputs.safetensors`.

use std::path::{Path, PathBuf};

use features::b::pack::{PackOptions, pack_scenario};
use features::b::packed::PackedScene;
use features::b::preprocess::{PreprocessOptions, preprocess};
use features::tensor::{ArrayData, TensorFile};

const SYNTH: [&str; 5] = [
    "synth0basic00000",
    "synth1sparsefar0",
    "synth2crowded000",
    "synth3tlheavy000",
    "synth4edgecases0",
];

/// (input tfrecord, record index, packed fixture, inputs fixture) for all 6 scenes.
fn cases() -> Option<Vec<(PathBuf, usize, PathBuf, PathBuf)>> {
    let real = testdata::shared_file("fixtures/features/b/motion_data_one_scenario")?;
    let synth = testdata::shared_file("fixtures/features/b/synthetic")?;
    let data = testdata::shared_file("data/womd/motion_data_one_scenario.tfrecord")?;
    let mut v = vec![(
        data,
        0,
        real.join("real_0_637f20cafde22ff8.packed.safetensors"),
        real.join("real_0_637f20cafde22ff8.inputs.safetensors"),
    )];
    for (i, id) in SYNTH.iter().enumerate() {
        v.push((
            synth.join("synthetic_scenarios.tfrecord"),
            i,
            synth.join(format!("synth_{i}_{id}.packed.safetensors")),
            synth.join(format!("synth_{i}_{id}.inputs.safetensors")),
        ));
    }
    Some(v)
}

fn scenario(path: &Path, index: usize) -> scene::Scenario {
    scene::womd::read_scenarios(path)
        .unwrap()
        .swap_remove(index)
}

/// Compares every tensor of `want` present in `got` (names in `skip` excluded); floats with
/// |a - b| <= abs + rel |b| where `mask(name, i)` says the entry counts.
fn compare(
    label: &str,
    got: &TensorFile,
    want: &TensorFile,
    skip: &[&str],
    abs: f32,
    rel: f32,
    mask: &dyn Fn(&str, &TensorFile, usize) -> bool,
) -> Vec<String> {
    let mut errors = Vec::new();
    for (name, w) in &want.tensors {
        if skip.contains(&name.as_str()) {
            continue;
        }
        let Some(g) = got.tensors.get(name) else {
            errors.push(format!("{label}: missing {name}"));
            continue;
        };
        if g.shape != w.shape {
            errors.push(format!(
                "{label}: {name} shape {:?} vs {:?}",
                g.shape, w.shape
            ));
            continue;
        }
        match (&g.data, &w.data) {
            (ArrayData::F32(a), ArrayData::F32(b)) => {
                let mut bad = 0;
                let mut first = None;
                let mut worst = 0.0f32;
                let mut max_diff = 0.0f32;
                for i in 0..a.len() {
                    if !mask(name, want, i) {
                        continue;
                    }
                    let d = (a[i] - b[i]).abs();
                    if d.is_finite() {
                        max_diff = max_diff.max(d);
                    }
                    let ok = d <= abs + rel * b[i].abs() || (a[i].is_nan() && b[i].is_nan());
                    if !ok {
                        bad += 1;
                        worst = worst.max(d);
                        first.get_or_insert((i, a[i], b[i]));
                    }
                }
                if max_diff > 0.0 {
                    eprintln!("{label}: {name}: max |diff| {max_diff:e}");
                }
                if bad > 0 {
                    errors.push(format!(
                        "{label}: {name}: {bad}/{} values off (worst {worst}), first {:?}",
                        a.len(),
                        first
                    ));
                }
            }
            (a, b) if a != b => {
                let n = match (a, b) {
                    (ArrayData::Bool(x), ArrayData::Bool(y)) => {
                        let i = x.iter().zip(y).position(|(p, q)| p != q);
                        format!(
                            "{} differ, first at {:?}",
                            x.iter().zip(y).filter(|(p, q)| p != q).count(),
                            i
                        )
                    }
                    (ArrayData::I64(x), ArrayData::I64(y)) => {
                        let i = x.iter().zip(y).position(|(p, q)| p != q);
                        format!(
                            "{} differ, first at {:?}: {:?} vs {:?}",
                            x.iter().zip(y).filter(|(p, q)| p != q).count(),
                            i,
                            i.map(|i| x[i]),
                            i.map(|i| y[i])
                        )
                    }
                    _ => "dtype differs".to_string(),
                };
                errors.push(format!("{label}: {name}: {n}"));
            }
            _ => {}
        }
    }
    errors
}

/// Valid-entry mask of the stage-2 float tensors (README 3.8: compare valid entries).
fn inputs_mask(name: &str, want: &TensorFile, i: usize) -> bool {
    let get = |n: &str| want.tensors[n].as_bool().unwrap();
    match name {
        "input/target_attr" => get("input/target_valid")[i / 26],
        "input/other_attr" => get("input/other_valid")[i / 26],
        "input/map_attr" => get("input/map_valid")[i / 38],
        "input/tl_attr" => get("input/tl_valid")[i / 23],
        "gt/pos" | "gt/vel" => get("gt/valid")[i / 2],
        "gt/spd" | "gt/yaw_bbox" => get("gt/valid")[i],
        _ => true,
    }
}

fn all(_: &str, _: &TensorFile, _: usize) -> bool {
    true
}

#[test]
fn stage1_packing_matches_reference() {
    let Some(cases) = cases() else {
        testdata::require_shared!("fixtures/features/b");
        return;
    };
    let mut errors = Vec::new();
    for (input, index, packed, _) in &cases {
        let s = scenario(input, *index);
        let ours = pack_scenario(&s, &PackOptions::default()).unwrap();
        assert!(ours.notes.is_empty(), "{:?}", ours.notes);
        let want = TensorFile::read(packed).unwrap();
        errors.extend(compare(
            &packed.file_name().unwrap().to_string_lossy(),
            &ours.to_tensor_file(),
            &want,
            &["agent/dest"],
            1e-6,
            1e-6,
            &all,
        ));
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn stage2_preprocessing_matches_reference() {
    let Some(cases) = cases() else {
        testdata::require_shared!("fixtures/features/b");
        return;
    };
    let errors: Vec<String> = cases
        .iter()
        .flat_map(|(_, _, packed, inputs)| {
            compare_inputs(&PackedScene::read(packed).unwrap(), inputs)
        })
        .collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// Stage 2 of `p` against the reference's `*.inputs.safetensors` at `inputs`: the differences.
fn compare_inputs(p: &PackedScene, inputs: &std::path::Path) -> Vec<String> {
    let ours = preprocess(p, &PreprocessOptions::default()).scene_file(0);
    let want = TensorFile::read(inputs).unwrap();
    compare(
        &inputs.file_name().unwrap().to_string_lossy(),
        &ours,
        &want,
        &[],
        1e-4,
        1e-5,
        &inputs_mask,
    )
}

#[test]
fn raw_scenario_to_inputs_matches_reference() {
    let Some(cases) = cases() else {
        testdata::require_shared!("fixtures/features/b");
        return;
    };
    let errors: Vec<String> = cases
        .iter()
        .flat_map(|(input, index, _, inputs)| {
            let s = scenario(input, *index);
            compare_inputs(&pack_scenario(&s, &PackOptions::default()).unwrap(), inputs)
        })
        .collect();
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

#[test]
fn the_comparison_catches_differences() {
    let Some(cases) = cases() else {
        testdata::require_shared!("fixtures/features/b");
        return;
    };
    let want = TensorFile::read(&cases[0].2).unwrap();
    let mut got = want.clone();
    if let Some(ArrayData::F32(v)) = got.tensors.get_mut("map/pos").map(|a| &mut a.data) {
        v[0] += 1e-3;
    }
    if let Some(ArrayData::Bool(v)) = got.tensors.get_mut("agent/valid").map(|a| &mut a.data) {
        v[0] = !v[0];
    }
    got.tensors.remove("tl_stop/dir");
    let errors = compare("perturbed", &got, &want, &[], 1e-6, 1e-6, &all);
    assert_eq!(errors.len(), 3, "{errors:?}");
}

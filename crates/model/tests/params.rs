//! Exact parameter counts and the weight-name mapping table against the reference key lists.

use burn::module::Module;
use model::{ModelAConfig, ModelBConfig, Projector, RedMotionA, RedMotionB};

fn reference_keys(path: &std::path::Path) -> Vec<(String, Vec<usize>)> {
    let text = std::fs::read_to_string(path).expect("keys file");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let mut it = l.split('\t');
            let key = it.next().unwrap_or_default().to_string();
            let shape = it
                .next()
                .unwrap_or("[]")
                .trim_matches(|c| c == '[' || c == ']')
                .split(',')
                .filter_map(|s| s.trim().parse::<usize>().ok())
                .collect();
            (key, shape)
        })
        .collect()
}

#[test]
fn model_a_parameter_count_is_exact() {
    let device = model::cpu();
    let mut c = ModelAConfig::paper_a();
    c.projector = Projector::None;
    let m = RedMotionA::new(&c, &device).unwrap();
    assert_eq!(m.num_params_core(), 9_181_338);
    let with_proj = RedMotionA::new(&ModelAConfig::paper_a(), &device).unwrap();
    assert_eq!(with_proj.num_params_core(), 9_181_338);
    assert_eq!(with_proj.num_params(), 12_110_490);
    // spec 2A: H = 50 / subsampling 5 and H = 50 without subsampling
    c.horizon = 50;
    c.subsampling = 5;
    assert_eq!(
        RedMotionA::new(&c, &device).unwrap().num_params_core(),
        9_072_978
    );
    c.subsampling = 1;
    assert_eq!(
        RedMotionA::new(&c, &device).unwrap().num_params_core(),
        9_134_898
    );
}

#[test]
fn model_b_parameter_count_is_exact() {
    let device = model::cpu();
    let m = RedMotionB::new(&ModelBConfig::tra_dec_b(), &device).unwrap();
    assert_eq!(m.num_params(), 6_379_409);
}

#[test]
fn model_a_keys_match_reference_list() {
    let p = testdata::require_shared!("fixtures/model/model-a.keys.txt");
    let mut want = reference_keys(&p);
    let m = RedMotionA::new(&ModelAConfig::paper_a(), &model::cpu()).unwrap();
    let mut got = m.keys();
    want.sort();
    got.sort();
    assert_eq!(got.len(), 436);
    assert_eq!(got, want);
}

#[test]
fn model_b_keys_match_reference_list() {
    let p = testdata::require_shared!("fixtures/model/model-b.keys.txt");
    let mut want = reference_keys(&p);
    let m = RedMotionB::new(&ModelBConfig::tra_dec_b(), &model::cpu()).unwrap();
    let mut got = m.keys();
    want.sort();
    got.sort();
    assert_eq!(got.len(), 468);
    assert_eq!(got, want);
}

#[test]
fn presets_and_toml_round_trip() {
    for name in ["paper-a", "tra-dec-b", "small-a", "small-b"] {
        let c = model::ModelConfig::preset(name).unwrap();
        let text = c.to_toml().unwrap();
        assert_eq!(model::ModelConfig::from_toml(&text).unwrap(), c, "{name}");
    }
    assert!(model::ModelConfig::preset("nope").is_err());
    assert!(model::ModelConfig::from_toml("variant = \"a\"\ndim = 3").is_err());
}

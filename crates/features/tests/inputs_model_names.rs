//! Our `*.inputs.safetensors` carry the tensors the model's `read_b_inputs` reads:
//! every name of the fixture `b-inputs.safetensors` (the reference forward kwargs), with the
//! same dtype and shape apart from the scene count (fixture S = 2, ours S = 1).

use features::b::pack::{PackOptions, pack_scenario};
use features::b::preprocess::{PreprocessOptions, preprocess};
use features::tensor::TensorFile;

#[test]
fn inputs_file_has_the_model_b_names_and_shapes() {
    let fixture = testdata::require_shared!("fixtures/model/b-inputs.safetensors");
    let want = TensorFile::read(&fixture).unwrap();
    let s = synth::generate_scenario(&synth::SynthConfig::default(), 3, 0).unwrap();
    let p = pack_scenario(&s, &PackOptions::default()).unwrap();
    let ours = preprocess(&p, &PreprocessOptions::default()).scene_file(0);
    let bytes = ours.to_bytes(std::path::Path::new("ours")).unwrap();
    let ours = TensorFile::from_bytes(std::path::Path::new("ours"), &bytes).unwrap();
    for (name, w) in &want.tensors {
        let g = ours
            .tensors
            .get(name)
            .unwrap_or_else(|| panic!("missing {name}"));
        assert_eq!(
            std::mem::discriminant(&g.data),
            std::mem::discriminant(&w.data),
            "{name} dtype"
        );
        if w.shape.is_empty() {
            assert!(g.shape.is_empty(), "{name} is a scalar");
        } else {
            assert_eq!(g.shape[0], 1, "{name}: one scene");
            assert_eq!(g.shape[1..], w.shape[1..], "{name} shape");
        }
    }
}

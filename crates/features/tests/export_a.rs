//! The CLI layout of variant A: one file per sample, fixture names, view B only with a seed.

use features::export::write_features;
use features::tensor::TensorFile;

#[test]
fn export_writes_fixture_layout_and_is_deterministic() {
    let input = testdata::require_shared!("data/womd/motion_data_one_example.tfrecord");
    let out = testdata::temp_dir("features-export");
    let plain = write_features(&input, &out.join("plain"), None).unwrap();
    assert_eq!((plain.scenes, plain.samples), (1, 8));
    let f = TensorFile::read(&plain.files[0]).unwrap();
    assert!(plain.files[0].ends_with("a3bb37c25ce56418/agent_obj7.safetensors"));
    assert_eq!(f.tensors["env_idx_padded"].shape, vec![1200]);
    assert_eq!(f.metadata["scenario_id"], "a3bb37c25ce56418");
    assert!(!f.tensors.contains_key("env_pos_b"));
    let a = write_features(&input, &out.join("a"), Some(5)).unwrap();
    let b = write_features(&input, &out.join("b"), Some(5)).unwrap();
    let fa = TensorFile::read(&a.files[3]).unwrap();
    let fb = TensorFile::read(&b.files[3]).unwrap();
    assert_eq!(fa, fb);
    let angle = fa.tensors["rbt_angle_deg"].as_f32().unwrap()[0];
    assert!(angle.abs() <= 10.0);
    assert_eq!(fa.tensors["env_pos_b_padded"].shape, vec![1200, 2]);
    // View A is unchanged by the augmentation.
    let fp = TensorFile::read(&plain.files[3]).unwrap();
    assert_eq!(fa.tensors["env_pos"], fp.tensors["env_pos"]);
    assert_ne!(fa.tensors["env_pos_b"], fp.tensors["env_pos"]);
}

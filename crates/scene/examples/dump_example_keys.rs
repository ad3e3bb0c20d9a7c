//! Prints every feature key of a tf.Example TFRecord with its dtype and length.
//! `cargo run -p scene --example dump_example_keys -- FILE`
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: dump_example_keys FILE")?;
    for ex in scene::womd::tf_example::read_examples(&path)? {
        println!("scenario {}", ex.scenario_id);
        for (k, v) in &ex.features {
            println!("  {k}: {} x {}", v.dtype(), v.len());
        }
    }
    Ok(())
}

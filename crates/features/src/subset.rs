//! Deterministic scene subsets (the paper's label-efficiency protocol fine-tunes on 12.5 % of
//! the training scenes): a scene belongs to the subset of fraction `f` when a stable hash of its
//! id, mapped to [0, 1), is below `f`. The choice depends only on the scenario id, so every
//! method, seed and epoch sees the same scenes, the subsets are nested (the 12.5 % subset lies
//! inside the 25 % one), and no list has to be stored.

use crate::a::sample::stable_hash;

/// Salt that decorrelates the subset from the other uses of [`stable_hash`].
const SUBSET_SALT: u64 = 0x5ce9_e5ab_5e7f_0125;

/// Whether the scene `scenario_id` lies in the subset of fraction `fraction` (1 = all scenes,
/// 0 = none).
pub fn in_scene_subset(scenario_id: &str, fraction: f64) -> bool {
    if fraction >= 1.0 {
        return true;
    }
    // SplitMix64 finaliser of the salted hash: uniform bits even for similar ids
    let mut z = stable_hash(scenario_id) ^ SUBSET_SALT;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    ((z >> 11) as f64 / (1u64 << 53) as f64) < fraction
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_are_nested_and_of_the_right_size() {
        let ids: Vec<String> = (0..20_000).map(|i| format!("synth-{i:06}")).collect();
        let count = |f: f64| ids.iter().filter(|s| in_scene_subset(s, f)).count();
        let eighth = count(0.125);
        assert!((2300..2700).contains(&eighth), "{eighth}");
        assert_eq!(count(1.0), ids.len());
        assert_eq!(count(0.0), 0);
        for s in &ids {
            if in_scene_subset(s, 0.125) {
                assert!(in_scene_subset(s, 0.25), "{s}");
            }
        }
    }
}

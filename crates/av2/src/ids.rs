//! WOMD integer track ids for AV2 string track ids.
//!
//! The rule (stable, collision-free, and the identity on ordinary AV2 ids):
//! 1. a track id that is the canonical decimal form of an `i32` (`"138951"`, `"0"`, `"-3"`; not
//!    `"007"`, `"+5"` or `"1e3"`) keeps that number — canonical form makes the map injective;
//! 2. every other id (the ego `"AV"`, non-numeric or out-of-range ids) gets, in track order, the
//!    smallest non-negative number above the largest id of rule 1 (or from 0 when there is none)
//!    that no track uses yet, wrapping round to 0 if `i32::MAX` is reached. In the real file the
//!    ego `AV` therefore becomes `max(numeric ids) + 1`.
//!
//! The original string is always kept in `Track::av2.track_id`, so the writer never depends on
//! this rule.

use std::collections::HashSet;

/// The number of a canonical decimal `i32` track id.
pub fn numeric_track_id(s: &str) -> Option<i32> {
    let n: i32 = s.parse().ok()?;
    (n.to_string() == s).then_some(n)
}

/// WOMD ids for the AV2 track ids `ids` (same order), by the rule in the module docs.
pub fn womd_track_ids<S: AsRef<str>>(ids: &[S]) -> Vec<i32> {
    let numeric: Vec<Option<i32>> = ids.iter().map(|s| numeric_track_id(s.as_ref())).collect();
    let mut used: HashSet<i32> = numeric.iter().flatten().copied().collect();
    let mut next = numeric
        .iter()
        .flatten()
        .max()
        .map_or(0, |m| m.checked_add(1).unwrap_or(0).max(0));
    numeric
        .into_iter()
        .map(|n| {
            n.unwrap_or_else(|| {
                // Fewer tracks than i32 values exist, so a free id is always found.
                while used.contains(&next) {
                    next = next.checked_add(1).unwrap_or(0);
                }
                used.insert(next);
                next
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_ids_are_kept_and_the_ego_goes_above_them() {
        assert_eq!(womd_track_ids(&["12", "AV", "7"]), vec![12, 13, 7]);
    }

    #[test]
    fn non_canonical_numbers_do_not_collide() {
        let ids = womd_track_ids(&["7", "007", "+7", "x", "8"]);
        assert_eq!(ids[0], 7);
        assert_eq!(ids[4], 8);
        let set: HashSet<i32> = ids.iter().copied().collect();
        assert_eq!(set.len(), ids.len(), "{ids:?}");
    }

    #[test]
    fn ids_near_the_top_wrap_without_collision() {
        let max = i32::MAX.to_string();
        let ids = womd_track_ids(&[max.as_str(), "AV", "0", "B"]);
        assert_eq!(ids, vec![i32::MAX, 1, 0, 2]);
        assert_eq!(womd_track_ids(&["AV", "x"]), vec![0, 1]);
        assert_eq!(numeric_track_id("99999999999"), None);
    }
}

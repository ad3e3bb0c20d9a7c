//! Precision/recall samples of the mAP metric and the PASCAL VOC all-points average precision,
//! in the float precision of the official code (precision and recall are `float` there).

/// One scored trajectory of one bucket: its raw confidence and whether it is a true positive.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrSample {
    pub confidence: f32,
    pub true_positive: bool,
}

/// The samples of one trajectory-type bucket and its number of ground-truth objects.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PrBucket {
    pub samples: Vec<PrSample>,
    /// Objects that contributed at least one sample (the recall denominator).
    pub num_ground_truth: u64,
}

impl PrBucket {
    /// Appends the samples and counts of `other`.
    pub fn merge(&mut self, other: &PrBucket) {
        self.samples.extend_from_slice(&other.samples);
        self.num_ground_truth += other.num_ground_truth;
    }

    /// Average precision of the bucket (0 without samples). Sorts the samples.
    pub fn average_precision(&mut self) -> f64 {
        average_precision(&mut self.samples, self.num_ground_truth)
    }
}

/// PASCAL VOC all-points average precision: samples sorted by confidence (descending; on equal
/// confidence false positives first, so ties never inflate precision), then the area under the
/// precision envelope, walking from the highest recall back to 0.
pub fn average_precision(samples: &mut [PrSample], num_ground_truth: u64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    samples.sort_by(|a, b| {
        b.confidence
            .partial_cmp(&a.confidence)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.true_positive.cmp(&b.true_positive))
    });
    let mut curve = Vec::with_capacity(samples.len());
    let mut true_positives = 0u64;
    for (i, s) in samples.iter().enumerate() {
        if s.true_positive {
            true_positives += 1;
        }
        let precision = true_positives as f32 / (i + 1) as f32;
        let recall = true_positives as f32 / num_ground_truth as f32;
        curve.push((precision, recall));
    }
    let mut highest = *curve.last().expect("non-empty");
    let mut area = 0.0f64;
    for &(precision, recall) in curve.iter().rev() {
        if precision > highest.0 {
            area += highest.0 as f64 * (highest.1 as f64 - recall as f64);
            highest = (precision, recall);
        }
    }
    area + highest.1 as f64 * highest.0 as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(confidence: f32, true_positive: bool) -> PrSample {
        PrSample {
            confidence,
            true_positive,
        }
    }

    #[test]
    fn perfect_ranking_gives_one() {
        let mut v = vec![s(0.9, true), s(0.8, true), s(0.1, false)];
        assert!((average_precision(&mut v, 2) - 1.0).abs() < 1e-7);
    }

    #[test]
    fn envelope_area_by_hand() {
        // Ranked: FP, TP, FP, TP with 2 ground-truth objects:
        // precision 0, .5, .333, .5; recall 0, .5, .5, 1.
        // Envelope: 0.5 on (0, 1] -> AP 0.5.
        let mut v = vec![s(0.9, false), s(0.8, true), s(0.7, false), s(0.6, true)];
        assert!((average_precision(&mut v, 2) - 0.5).abs() < 1e-7);
        // Missing ground truth (recall never reaches 1): 1 TP of 4 objects at rank 1 -> 0.25.
        let mut v = vec![s(0.9, true), s(0.5, false)];
        assert!((average_precision(&mut v, 4) - 0.25).abs() < 1e-7);
    }

    #[test]
    fn ties_put_false_positives_first() {
        let mut v = vec![s(0.5, true), s(0.5, false)];
        // FP first: precision 0 then 0.5 at recall 1 -> 0.5.
        assert!((average_precision(&mut v, 1) - 0.5).abs() < 1e-7);
    }

    #[test]
    fn no_samples_is_zero() {
        assert_eq!(average_precision(&mut [], 3), 0.0);
    }
}

//! Submission files round-trip (binproto, tar.gz of shards, AV2 parquet) and the in-memory
//! evaluation API on generated scenarios.

mod common;

use metrics::submission::av2_parquet::{
    Av2SubmissionRow, read_av2_submission, write_av2_submission,
};
use metrics::submission::proto::SubmissionType;
use metrics::submission::womd_file::{
    SubmissionHeader, build_submission, predictions_from_submission, read_binproto,
    read_submission, write_binproto, write_tar_gz,
};
use metrics::{MotionMetricsConfig, evaluate_predictions, evaluate_womd};

fn header() -> SubmissionHeader {
    SubmissionHeader {
        account_name: "me@example.org".into(),
        unique_method_name: "cv-baseline".into(),
        authors: vec!["A. Author".into()],
        affiliation: "Nowhere".into(),
        description: "constant velocity".into(),
        method_link: "https://example.invalid".into(),
        num_model_parameters: "0".into(),
        ..Default::default()
    }
}

#[test]
fn binproto_and_tar_gz_round_trip_with_header() {
    let scenarios: Vec<_> = (0..5).map(|i| common::scenario(&format!("s{i}"))).collect();
    let preds: Vec<_> = scenarios.iter().map(common::predictions).collect();
    let dir = testdata::temp_dir("metrics-submission");
    let h = header();

    let bin = dir.join("sub.binproto");
    write_binproto(&bin, &build_submission(&h, &preds)).unwrap();
    let back = read_binproto(&bin).unwrap();
    assert_eq!(SubmissionHeader::from_submission(&back), h);
    assert_eq!(predictions_from_submission(&back).unwrap(), preds);

    let tgz = dir.join("sub.tar.gz");
    write_tar_gz(&tgz, &h, &preds, "motion_submission.binproto", 3).unwrap();
    let loaded = read_submission(&tgz).unwrap();
    assert_eq!(loaded.shard_names.len(), 3);
    assert!(loaded.shard_names[0].ends_with("-00000-of-00003"));
    // Every member is a regular file with typeflag '0' (byte 156 of its header), as GNU tar
    // and Python's tarfile write it, not the old-style NUL.
    let gz = flate2::read::GzDecoder::new(std::fs::File::open(&tgz).unwrap());
    let mut archive = tar::Archive::new(gz);
    let flags: Vec<u8> = archive
        .entries()
        .unwrap()
        .map(|e| e.unwrap().header().as_bytes()[156])
        .collect();
    assert_eq!(flags, vec![b'0'; 3]);
    assert!(loaded.shards_with_other_header.is_empty());
    assert_eq!(SubmissionHeader::from_submission(&loaded.submission), h);
    assert_eq!(
        predictions_from_submission(&loaded.submission).unwrap(),
        preds
    );

    // The same numbers from both files, through the streaming file API.
    let shard = dir.join("gt.tfrecord");
    scene::womd::write_scenarios(&shard, &scenarios).unwrap();
    let config = MotionMetricsConfig::challenge();
    let a = evaluate_womd(std::slice::from_ref(&shard), &bin, &config).unwrap();
    let b = evaluate_womd(std::slice::from_ref(&shard), &tgz, &config).unwrap();
    assert_eq!(a.to_json(), b.to_json());
    assert_eq!(a.counts.scenarios, 5);
    assert_eq!(a.counts.predicted_objects, 10);
}

#[test]
fn corrupt_submission_files_are_typed_errors() {
    let dir = testdata::temp_dir("metrics-corrupt");
    let bad = dir.join("bad.binproto");
    std::fs::write(&bad, [0xff, 0xff, 0xff]).unwrap();
    let e = read_submission(&bad).unwrap_err();
    assert!(e.to_string().contains("MotionChallengeSubmission"), "{e}");
    let gz = dir.join("bad.tar.gz");
    std::fs::write(&gz, [0x1f, 0x8b, 0, 1, 2]).unwrap();
    assert!(read_submission(&gz).is_err());
}

#[test]
fn perfect_predictions_score_perfectly_in_memory() {
    let scenarios: Vec<_> = (0..3).map(|i| common::scenario(&format!("p{i}"))).collect();
    let preds: Vec<_> = scenarios.iter().map(common::predictions).collect();
    let r = evaluate_predictions(&MotionMetricsConfig::challenge(), &scenarios, &preds).unwrap();
    let v = r.breakdown("TYPE_VEHICLE_15").unwrap().metrics.unwrap();
    assert!(v.min_ade < 1e-5 && v.min_fde < 1e-5, "{v:?}");
    assert_eq!(v.miss_rate, 0.0);
    assert_eq!(v.overlap_rate, 0.0);
    assert_eq!(v.map, 1.0);
    assert!(r.breakdown("TYPE_CYCLIST_5").unwrap().metrics.is_none());
    assert_eq!(r.n_breakdowns_averaged, 6);
    let table = r.to_table();
    assert!(
        table.contains("TYPE_PEDESTRIAN_9") && table.contains("MEAN"),
        "{table}"
    );
    assert_eq!(r.to_json()["breakdowns"]["TYPE_CYCLIST_5"]["map"], -1.0);

    // An unknown scenario and a missing object are errors naming them.
    let mut unknown = preds.clone();
    unknown[0].scenario_id = "nope".into();
    let e =
        evaluate_predictions(&MotionMetricsConfig::challenge(), &scenarios, &unknown).unwrap_err();
    assert!(e.to_string().contains("nope"), "{e}");
    let mut missing = preds.clone();
    missing[1].groups.remove(1);
    let e =
        evaluate_predictions(&MotionMetricsConfig::challenge(), &scenarios, &missing).unwrap_err();
    assert!(
        e.to_string().contains("p1") && e.to_string().contains("object 11"),
        "{e}"
    );
}

#[test]
fn interaction_submissions_round_trip_as_joint_predictions() {
    let s = common::scenario("j0");
    let mut h = header();
    h.submission_type = SubmissionType::InteractionPrediction;
    let single = common::predictions(&s);
    // One group with both agents per mode.
    let joint = metrics::ScenarioPrediction {
        scenario_id: s.id.clone(),
        groups: vec![metrics::PredictionGroup {
            modes: (0..6)
                .map(|k| metrics::JointMode {
                    confidence: single.groups[0].modes[k].confidence,
                    agents: vec![
                        single.groups[0].modes[k].agents[0].clone(),
                        single.groups[1].modes[k].agents[0].clone(),
                    ],
                })
                .collect(),
        }],
    };
    let sub = build_submission(&h, std::slice::from_ref(&joint));
    assert_eq!(
        predictions_from_submission(&sub).unwrap(),
        vec![joint.clone()]
    );
    let r = evaluate_predictions(&MotionMetricsConfig::challenge(), &[s], &[joint]).unwrap();
    // A joint group takes the highest-priority type of its agents: pedestrian.
    assert!(r.breakdown("TYPE_PEDESTRIAN_5").unwrap().metrics.is_some());
    assert!(r.breakdown("TYPE_VEHICLE_5").unwrap().metrics.is_none());
}

#[test]
fn av2_parquet_round_trip() {
    let dir = testdata::temp_dir("metrics-av2");
    let rows: Vec<Av2SubmissionRow> = (0..6)
        .map(|k| Av2SubmissionRow {
            scenario_id: "abc".into(),
            track_id: "42".into(),
            probability: 1.0 / 6.0,
            predicted_trajectory_x: (0..60).map(|i| i as f64 + k as f64).collect(),
            predicted_trajectory_y: (0..60).map(|i| -(i as f64)).collect(),
        })
        .collect();
    let p = dir.join("sub.parquet");
    write_av2_submission(&p, &rows).unwrap();
    assert_eq!(read_av2_submission(&p).unwrap(), rows);
}

#[test]
fn av2_fixture_submission_parquet_reads_in_file_order() {
    let p = testdata::require_shared!("fixtures/av2-metrics/av2_real_duplicates.parquet");
    let rows = read_av2_submission(&p).unwrap();
    let probs: Vec<f64> = rows.iter().map(|r| r.probability).collect();
    assert_eq!(probs, vec![0.1, 0.3, 0.25, 0.05, 0.2, 0.1]);
    assert!(
        rows.iter()
            .all(|r| r.predicted_trajectory_x.len() == 60 && r.track_id == "138951")
    );
}

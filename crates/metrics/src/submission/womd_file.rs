//! WOMD `MotionChallengeSubmission` files: building them from predictions (header settable),
//! converting them back, and reading/writing a single `.binproto`/`.bin` message or the
//! `.tar.gz` of shards that users upload.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use prost::Message;

use super::proto::{
    ChallengeScenarioPredictions, JointPrediction, MotionChallengeSubmission, ObjectTrajectory,
    PredictionSet, PredictionSetKind, ScoredJointTrajectory, ScoredTrajectory,
    SingleObjectPrediction, SubmissionType, Trajectory,
};
use crate::error::{MetricsError, Result};
use crate::prediction::{AgentTrajectory, JointMode, PredictionGroup, ScenarioPrediction};

/// The header fields of a submission.
#[derive(Debug, Clone, PartialEq)]
pub struct SubmissionHeader {
    pub submission_type: SubmissionType,
    pub account_name: String,
    pub unique_method_name: String,
    pub authors: Vec<String>,
    pub affiliation: String,
    pub description: String,
    pub method_link: String,
    pub uses_lidar_data: bool,
    pub uses_camera_data: bool,
    pub uses_public_model_pretraining: bool,
    pub public_model_names: Vec<String>,
    pub num_model_parameters: String,
}

impl Default for SubmissionHeader {
    fn default() -> Self {
        Self {
            submission_type: SubmissionType::MotionPrediction,
            account_name: String::new(),
            unique_method_name: String::new(),
            authors: Vec::new(),
            affiliation: String::new(),
            description: String::new(),
            method_link: String::new(),
            uses_lidar_data: false,
            uses_camera_data: false,
            uses_public_model_pretraining: false,
            public_model_names: Vec::new(),
            num_model_parameters: String::new(),
        }
    }
}

fn non_empty(s: &str) -> Option<String> {
    (!s.is_empty()).then(|| s.to_string())
}

impl SubmissionHeader {
    /// Writes the header fields into a submission message (empty strings stay unset).
    pub fn apply(&self, s: &mut MotionChallengeSubmission) {
        s.submission_type = Some(self.submission_type as i32);
        s.account_name = non_empty(&self.account_name);
        s.unique_method_name = non_empty(&self.unique_method_name);
        s.authors = self.authors.clone();
        s.affiliation = non_empty(&self.affiliation);
        s.description = non_empty(&self.description);
        s.method_link = non_empty(&self.method_link);
        s.uses_lidar_data = Some(self.uses_lidar_data);
        s.uses_camera_data = Some(self.uses_camera_data);
        s.uses_public_model_pretraining = Some(self.uses_public_model_pretraining);
        s.public_model_names = self.public_model_names.clone();
        s.num_model_parameters = non_empty(&self.num_model_parameters);
    }

    /// Reads the header fields of a submission (unset fields become empty/false; an unknown
    /// submission type becomes `Unknown`).
    pub fn from_submission(s: &MotionChallengeSubmission) -> Self {
        Self {
            submission_type: s
                .submission_type
                .and_then(|v| SubmissionType::try_from(v).ok())
                .unwrap_or(SubmissionType::Unknown),
            account_name: s.account_name.clone().unwrap_or_default(),
            unique_method_name: s.unique_method_name.clone().unwrap_or_default(),
            authors: s.authors.clone(),
            affiliation: s.affiliation.clone().unwrap_or_default(),
            description: s.description.clone().unwrap_or_default(),
            method_link: s.method_link.clone().unwrap_or_default(),
            uses_lidar_data: s.uses_lidar_data.unwrap_or(false),
            uses_camera_data: s.uses_camera_data.unwrap_or(false),
            uses_public_model_pretraining: s.uses_public_model_pretraining.unwrap_or(false),
            public_model_names: s.public_model_names.clone(),
            num_model_parameters: s.num_model_parameters.clone().unwrap_or_default(),
        }
    }
}

fn trajectory(a: &AgentTrajectory) -> Trajectory {
    Trajectory {
        center_x: a.center_x.clone(),
        center_y: a.center_y.clone(),
    }
}

/// The proto of one scenario's predictions. Groups with one agent per mode become
/// `single_predictions`; when the header says interaction, groups become one `joint_prediction`.
pub fn scenario_to_proto(
    p: &ScenarioPrediction,
    submission_type: SubmissionType,
) -> ChallengeScenarioPredictions {
    let set = if submission_type == SubmissionType::InteractionPrediction {
        PredictionSetKind::JointPrediction(JointPrediction {
            joint_trajectories: p
                .groups
                .iter()
                .flat_map(|g| &g.modes)
                .map(|m| ScoredJointTrajectory {
                    trajectories: m
                        .agents
                        .iter()
                        .map(|a| ObjectTrajectory {
                            object_id: Some(a.object_id),
                            trajectory: Some(trajectory(a)),
                        })
                        .collect(),
                    confidence: Some(m.confidence),
                })
                .collect(),
        })
    } else {
        PredictionSetKind::SinglePredictions(PredictionSet {
            predictions: p
                .groups
                .iter()
                .map(|g| SingleObjectPrediction {
                    object_id: g.object_ids().first().copied(),
                    trajectories: g
                        .modes
                        .iter()
                        .flat_map(|m| {
                            m.agents.iter().map(|a| ScoredTrajectory {
                                trajectory: Some(trajectory(a)),
                                confidence: Some(m.confidence),
                            })
                        })
                        .collect(),
                })
                .collect(),
        })
    };
    ChallengeScenarioPredictions {
        scenario_id: Some(p.scenario_id.clone()),
        prediction_set: Some(set),
    }
}

/// A whole submission message from a header and per-scenario predictions.
pub fn build_submission(
    header: &SubmissionHeader,
    predictions: &[ScenarioPrediction],
) -> MotionChallengeSubmission {
    let mut s = MotionChallengeSubmission {
        scenario_predictions: predictions
            .iter()
            .map(|p| scenario_to_proto(p, header.submission_type))
            .collect(),
        ..Default::default()
    };
    header.apply(&mut s);
    s
}

fn agent_from_proto(object_id: i32, t: Option<&Trajectory>) -> AgentTrajectory {
    AgentTrajectory {
        object_id,
        center_x: t.map(|t| t.center_x.clone()).unwrap_or_default(),
        center_y: t.map(|t| t.center_y.clone()).unwrap_or_default(),
    }
}

/// The in-memory predictions of one scenario entry. Missing ids or prediction sets are errors
/// (the validator reports them per object first); a missing trajectory becomes an empty one,
/// which the metrics reject for its point count.
pub fn scenario_from_proto(p: &ChallengeScenarioPredictions) -> Result<ScenarioPrediction> {
    let scenario_id = p.scenario_id.clone().unwrap_or_default();
    let err = |object_id, what: &str| MetricsError::Prediction {
        scenario_id: scenario_id.clone(),
        object_id,
        what: what.to_string(),
    };
    let groups = match &p.prediction_set {
        None => {
            return Err(err(
                None,
                "neither single_predictions nor joint_prediction is set",
            ));
        }
        Some(PredictionSetKind::SinglePredictions(set)) => set
            .predictions
            .iter()
            .map(|o| {
                let id = o
                    .object_id
                    .ok_or_else(|| err(None, "SingleObjectPrediction without object_id"))?;
                Ok(PredictionGroup {
                    modes: o
                        .trajectories
                        .iter()
                        .map(|t| JointMode {
                            confidence: t.confidence.unwrap_or(0.0),
                            agents: vec![agent_from_proto(id, t.trajectory.as_ref())],
                        })
                        .collect(),
                })
            })
            .collect::<Result<Vec<_>>>()?,
        Some(PredictionSetKind::JointPrediction(j)) => {
            let modes = j
                .joint_trajectories
                .iter()
                .map(|jt| {
                    Ok(JointMode {
                        confidence: jt.confidence.unwrap_or(0.0),
                        agents: jt
                            .trajectories
                            .iter()
                            .map(|o| {
                                let id = o.object_id.ok_or_else(|| {
                                    err(None, "ObjectTrajectory without object_id")
                                })?;
                                Ok(agent_from_proto(id, o.trajectory.as_ref()))
                            })
                            .collect::<Result<Vec<_>>>()?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            vec![PredictionGroup { modes }]
        }
    };
    Ok(ScenarioPrediction {
        scenario_id,
        groups,
    })
}

/// All scenario entries of a submission, in submission order.
pub fn predictions_from_submission(
    s: &MotionChallengeSubmission,
) -> Result<Vec<ScenarioPrediction>> {
    s.scenario_predictions
        .iter()
        .map(scenario_from_proto)
        .collect()
}

/// Writes one serialized `MotionChallengeSubmission` (no framing).
pub fn write_binproto(path: &Path, submission: &MotionChallengeSubmission) -> Result<()> {
    std::fs::write(path, submission.encode_to_vec()).map_err(|e| MetricsError::io(path, e))
}

fn decode(path: &Path, bytes: &[u8]) -> Result<MotionChallengeSubmission> {
    MotionChallengeSubmission::decode(bytes).map_err(|e| MetricsError::Decode {
        path: path.to_path_buf(),
        message: "MotionChallengeSubmission",
        detail: e.to_string(),
    })
}

/// Reads one serialized `MotionChallengeSubmission`.
pub fn read_binproto(path: &Path) -> Result<MotionChallengeSubmission> {
    let bytes = std::fs::read(path).map_err(|e| MetricsError::io(path, e))?;
    decode(path, &bytes)
}

/// Writes the upload archive: the scenarios split into `shards` consecutive parts, each a full
/// submission with the same header, named `<base>-NNNNN-of-MMMMM` inside a gzip'ed tar.
pub fn write_tar_gz(
    path: &Path,
    header: &SubmissionHeader,
    predictions: &[ScenarioPrediction],
    base_name: &str,
    shards: usize,
) -> Result<()> {
    let shards = shards.max(1);
    let per_shard = predictions.len().div_ceil(shards).max(1);
    let members: Vec<(String, Vec<u8>)> = (0..shards)
        .map(|i| {
            let part = predictions
                .get(i * per_shard..((i + 1) * per_shard).min(predictions.len()))
                .unwrap_or(&[]);
            let name = format!("{base_name}-{i:05}-of-{shards:05}");
            (name, build_submission(header, part).encode_to_vec())
        })
        .collect();
    write_tar_gz_members(path, &members)
}

/// Writes a gzip'ed tar of regular-file members (name, bytes) in the given order: the form the
/// challenge server accepts for `MotionChallengeSubmission` shards.
pub fn write_tar_gz_members(path: &Path, members: &[(String, Vec<u8>)]) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| MetricsError::io(path, e))?;
    let gz = flate2::write::GzEncoder::new(file, flate2::Compression::default());
    let mut tar = tar::Builder::new(gz);
    for (name, bytes) in members {
        let mut h = tar::Header::new_gnu();
        // '0' (regular file), not the old-style NUL typeflag a fresh header carries.
        h.set_entry_type(tar::EntryType::Regular);
        h.set_size(bytes.len() as u64);
        h.set_mode(0o644);
        h.set_cksum();
        tar.append_data(&mut h, name, bytes.as_slice())
            .map_err(|e| MetricsError::io(path, e))?;
    }
    let gz = tar.into_inner().map_err(|e| MetricsError::io(path, e))?;
    gz.finish()
        .and_then(|mut f| f.flush())
        .map_err(|e| MetricsError::io(path, e))
}

/// A submission read from disk: shards merged in name order.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedSubmission {
    pub path: PathBuf,
    /// The merged message: the first shard's header and every shard's scenario entries.
    pub submission: MotionChallengeSubmission,
    /// Shard names inside the archive (empty for a single message file).
    pub shard_names: Vec<String>,
    /// Shards whose header differs from the first shard's.
    pub shards_with_other_header: Vec<String>,
}

/// Reads a `.binproto`/`.bin` message or a `.tar.gz` of shards (detected by the gzip magic).
pub fn read_submission(path: &Path) -> Result<LoadedSubmission> {
    let bytes = std::fs::read(path).map_err(|e| MetricsError::io(path, e))?;
    read_submission_bytes(path, &bytes)
}

/// [`read_submission`] of a file's contents; `path` names the source in errors.
pub fn read_submission_bytes(path: &Path, bytes: &[u8]) -> Result<LoadedSubmission> {
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Ok(LoadedSubmission {
            path: path.to_path_buf(),
            submission: decode(path, bytes)?,
            shard_names: Vec::new(),
            shards_with_other_header: Vec::new(),
        });
    }
    let mut archive = tar::Archive::new(flate2::read::GzDecoder::new(bytes));
    let mut shards: Vec<(String, Vec<u8>)> = Vec::new();
    let entries = archive
        .entries()
        .map_err(|e| MetricsError::bad_file(path, format!("not a tar.gz archive: {e}")))?;
    for entry in entries {
        let mut entry =
            entry.map_err(|e| MetricsError::bad_file(path, format!("bad tar entry: {e}")))?;
        if !entry.header().entry_type().is_file() {
            continue;
        }
        let name = entry
            .path()
            .map(|p| p.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut data = Vec::new();
        entry
            .read_to_end(&mut data)
            .map_err(|e| MetricsError::bad_file(path, format!("entry {name}: {e}")))?;
        shards.push((name, data));
    }
    if shards.is_empty() {
        return Err(MetricsError::bad_file(
            path,
            "archive holds no submission shard",
        ));
    }
    shards.sort_by(|a, b| a.0.cmp(&b.0));
    let mut merged: Option<MotionChallengeSubmission> = None;
    let mut other_header = Vec::new();
    for (name, data) in &shards {
        let mut shard = MotionChallengeSubmission::decode(data.as_slice()).map_err(|e| {
            MetricsError::Decode {
                path: path.join(name),
                message: "MotionChallengeSubmission",
                detail: e.to_string(),
            }
        })?;
        match &mut merged {
            None => merged = Some(shard),
            Some(m) => {
                if SubmissionHeader::from_submission(m) != SubmissionHeader::from_submission(&shard)
                {
                    other_header.push(name.clone());
                }
                m.scenario_predictions
                    .append(&mut shard.scenario_predictions);
            }
        }
    }
    Ok(LoadedSubmission {
        path: path.to_path_buf(),
        submission: merged.expect("at least one shard"),
        shard_names: shards.into_iter().map(|(n, _)| n).collect(),
        shards_with_other_header: other_header,
    })
}

//! Submission files: WOMD `MotionChallengeSubmission` protos (single message or tar.gz of
//! shards) and the Argoverse 2 submission parquet.

pub mod av2_parquet;
pub mod proto;
pub mod womd_file;

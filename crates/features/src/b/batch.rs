//! The one host-side layout of variant-B data: [`BBatch`], S preprocessed scenes of 8 targets
//! each, whose [`BNetworkInputs`] are what the network reads (the model crate turns them into
//! device tensors once). [`super::preprocess::preprocess`] writes a batch of one scene; the
//! stream and the predictor concatenate those.

use std::ops::Range;

use super::packed::{N_AGENT, N_CMD, N_HIST, N_PL_NODE};
use super::preprocess::{
    AGENT_ATTR, MAP_ATTR, N_FUTURE, N_MAP, N_OTHER, N_TARGET, N_TL, TL_ATTR, cos_sin,
};
use crate::tensor::{Array, TensorFile, take_rows};

/// The arrays the variant-B network reads, for S scenes x `n_target` targets, row-major. With
/// T = history steps, O = `n_other`, M = `n_map`, P = polyline nodes, L = `n_tl`:
/// `target_valid` [S, 8, T], `target_type` [S, 8, 3], `target_attr` [S, 8, T, 26],
/// `other_valid` [S, 8, O, T], `other_attr` [S, 8, O, T, 26], `tl_valid` [S, 8, T, L],
/// `tl_attr` [S, 8, T, L, 23], `map_valid` [S, 8, M, P], `map_attr` [S, 8, M, P, 38].
///
/// Preprocessing fills them at the reference's sizes (8 / 48 / 128 / 24); fixtures and
/// benchmarks may use others, so the sizes travel with the arrays (the model checks them
/// against its configuration).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BNetworkInputs {
    /// Scenes S.
    pub scenes: usize,
    /// Targets per scene (8).
    pub n_target: usize,
    /// Other agents O per target (48).
    pub n_other: usize,
    /// Polylines M per target (128).
    pub n_map: usize,
    /// Traffic lights L per target and step (24).
    pub n_tl: usize,
    pub target_valid: Vec<bool>,
    /// One-hot vehicle, pedestrian, cyclist.
    pub target_type: Vec<bool>,
    pub target_attr: Vec<f32>,
    pub other_valid: Vec<bool>,
    pub other_attr: Vec<f32>,
    pub tl_valid: Vec<bool>,
    pub tl_attr: Vec<f32>,
    pub map_valid: Vec<bool>,
    pub map_attr: Vec<f32>,
}

impl BNetworkInputs {
    /// The reference tensor names of the network's forward arguments (the fixtures'
    /// `b-inputs` names, and those of our `*.inputs.safetensors`).
    pub const NAMES: [&'static str; 9] = [
        "target_valid",
        "target_type",
        "target_attr",
        "other_valid",
        "other_attr",
        "tl_valid",
        "tl_attr",
        "map_valid",
        "map_attr",
    ];

    /// Empty arrays at the reference's sizes, for preprocessing to fill (S = 0).
    fn reference_sizes() -> Self {
        BNetworkInputs {
            n_target: N_TARGET,
            n_other: N_OTHER,
            n_map: N_MAP,
            n_tl: N_TL,
            ..Default::default()
        }
    }

    /// Target rows S·n_target.
    pub fn n_batch(&self) -> usize {
        self.scenes * self.n_target
    }

    /// The parts' scenes in one batch. The parts share their sizes (the first's are taken; the
    /// model's length checks reject a batch where they did not).
    pub fn concat(parts: &[&BNetworkInputs]) -> BNetworkInputs {
        fn cat<T: Copy>(parts: &[&BNetworkInputs], f: impl Fn(&BNetworkInputs) -> &[T]) -> Vec<T> {
            parts.iter().flat_map(|p| f(p).iter().copied()).collect()
        }
        // The sizes of the first part (its arrays are not copied for that).
        let size = |f: fn(&BNetworkInputs) -> usize| parts.first().map_or(0, |p| f(p));
        BNetworkInputs {
            scenes: parts.iter().map(|p| p.scenes).sum(),
            n_target: size(|p| p.n_target),
            n_other: size(|p| p.n_other),
            n_map: size(|p| p.n_map),
            n_tl: size(|p| p.n_tl),
            target_valid: cat(parts, |p| &p.target_valid),
            target_type: cat(parts, |p| &p.target_type),
            target_attr: cat(parts, |p| &p.target_attr),
            other_valid: cat(parts, |p| &p.other_valid),
            other_attr: cat(parts, |p| &p.other_attr),
            tl_valid: cat(parts, |p| &p.tl_valid),
            tl_attr: cat(parts, |p| &p.tl_attr),
            map_valid: cat(parts, |p| &p.map_valid),
            map_attr: cat(parts, |p| &p.map_attr),
        }
    }

    /// Scenes `r`.
    pub fn scenes(&self, r: Range<usize>) -> BNetworkInputs {
        let n = self.scenes;
        BNetworkInputs {
            scenes: r.len(),
            target_valid: take_rows(&self.target_valid, n, &r),
            target_type: take_rows(&self.target_type, n, &r),
            target_attr: take_rows(&self.target_attr, n, &r),
            other_valid: take_rows(&self.other_valid, n, &r),
            other_attr: take_rows(&self.other_attr, n, &r),
            tl_valid: take_rows(&self.tl_valid, n, &r),
            tl_attr: take_rows(&self.tl_attr, n, &r),
            map_valid: take_rows(&self.map_valid, n, &r),
            map_attr: take_rows(&self.map_attr, n, &r),
            n_target: self.n_target,
            n_other: self.n_other,
            n_map: self.n_map,
            n_tl: self.n_tl,
        }
    }
}

/// S preprocessed variant-B scenes x 8 targets: the network's inputs and, per target, its frame,
/// ground truth, the reference's selections and the ids a submission needs. Row-major; shapes
/// in the field docs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BBatch {
    /// What the network reads (`inputs.scenes` = S).
    pub inputs: BNetworkInputs,
    /// `[S, 8, 2]` target current position, scene frame.
    pub ref_pos: Vec<f32>,
    /// `[S, 8, 2, 2]` [[cos, -sin], [sin, cos]] of the target's current yaw.
    pub ref_rot: Vec<f32>,
    /// `[S, 8]` target slot in the 64 packed agents.
    pub ref_idx: Vec<i64>,
    /// `[S, 8, 3]` role one-hot (sdc, interest, predict).
    pub ref_role: Vec<bool>,
    /// `[S, 8, 3]` type one-hot.
    pub ref_type: Vec<bool>,
    /// `[S, 8, 80]`.
    pub gt_valid: Vec<bool>,
    /// `[S, 8, 80, 2]` target frame.
    pub gt_pos: Vec<f32>,
    /// `[S, 8, 80, 2]` target frame.
    pub gt_vel: Vec<f32>,
    /// `[S, 8, 80]`.
    pub gt_spd: Vec<f32>,
    /// `[S, 8, 80]` yaw - psi (not wrapped).
    pub gt_yaw_bbox: Vec<f32>,
    /// `[S, 8, 8]` driving command one-hot.
    pub gt_cmd: Vec<bool>,
    /// `[S, 8, 48]` other-agent slots per target, nearest first.
    pub sel_other: Vec<i64>,
    /// `[S, 8, 128]` polyline indices per target, nearest first.
    pub sel_map: Vec<i64>,
    /// `[S, 8, 11, 24]` stop-point indices per target and step, nearest first.
    pub sel_tl: Vec<i64>,
    /// `[S, 2]` scene-frame origin in the world.
    pub scenario_center: Vec<f32>,
    /// `[S]` scene-frame yaw.
    pub scenario_yaw: Vec<f32>,
    /// `[S]`.
    pub scenario_id: Vec<String>,
    /// `[S, 8]` WOMD object id of each target (-1: an empty slot chosen as target, all invalid).
    pub target_object_id: Vec<i64>,
    /// `[S, 64]` packed slot -> WOMD object id (-1 empty).
    pub agent_object_id: Vec<i64>,
}

impl BBatch {
    /// An empty scene for preprocessing to fill: the reference's sizes, S = 1.
    pub(crate) fn one_scene(
        scenario_id: String,
        center: [f32; 2],
        yaw: f32,
        agent_object_id: Vec<i64>,
    ) -> BBatch {
        BBatch {
            inputs: BNetworkInputs {
                scenes: 1,
                ..BNetworkInputs::reference_sizes()
            },
            scenario_center: center.to_vec(),
            scenario_yaw: vec![yaw],
            scenario_id: vec![scenario_id],
            agent_object_id,
            ..Default::default()
        }
    }

    /// Scenes S.
    pub fn size(&self) -> usize {
        self.inputs.scenes
    }

    /// The parts' scenes in one batch, in order.
    pub fn concat(parts: &[&BBatch]) -> BBatch {
        fn cat<T: Clone>(parts: &[&BBatch], f: impl Fn(&BBatch) -> &[T]) -> Vec<T> {
            parts.iter().flat_map(|b| f(b).iter().cloned()).collect()
        }
        let inputs: Vec<&BNetworkInputs> = parts.iter().map(|b| &b.inputs).collect();
        BBatch {
            inputs: BNetworkInputs::concat(&inputs),
            ref_pos: cat(parts, |b| &b.ref_pos),
            ref_rot: cat(parts, |b| &b.ref_rot),
            ref_idx: cat(parts, |b| &b.ref_idx),
            ref_role: cat(parts, |b| &b.ref_role),
            ref_type: cat(parts, |b| &b.ref_type),
            gt_valid: cat(parts, |b| &b.gt_valid),
            gt_pos: cat(parts, |b| &b.gt_pos),
            gt_vel: cat(parts, |b| &b.gt_vel),
            gt_spd: cat(parts, |b| &b.gt_spd),
            gt_yaw_bbox: cat(parts, |b| &b.gt_yaw_bbox),
            gt_cmd: cat(parts, |b| &b.gt_cmd),
            sel_other: cat(parts, |b| &b.sel_other),
            sel_map: cat(parts, |b| &b.sel_map),
            sel_tl: cat(parts, |b| &b.sel_tl),
            scenario_center: cat(parts, |b| &b.scenario_center),
            scenario_yaw: cat(parts, |b| &b.scenario_yaw),
            scenario_id: cat(parts, |b| &b.scenario_id),
            target_object_id: cat(parts, |b| &b.target_object_id),
            agent_object_id: cat(parts, |b| &b.agent_object_id),
        }
    }

    /// Scenes `r` of the batch.
    pub fn rows(&self, r: Range<usize>) -> BBatch {
        let n = self.size();
        macro_rules! take {
            ($f:ident) => {
                take_rows(&self.$f, n, &r)
            };
        }
        BBatch {
            inputs: self.inputs.scenes(r.clone()),
            ref_pos: take!(ref_pos),
            ref_rot: take!(ref_rot),
            ref_idx: take!(ref_idx),
            ref_role: take!(ref_role),
            ref_type: take!(ref_type),
            gt_valid: take!(gt_valid),
            gt_pos: take!(gt_pos),
            gt_vel: take!(gt_vel),
            gt_spd: take!(gt_spd),
            gt_yaw_bbox: take!(gt_yaw_bbox),
            gt_cmd: take!(gt_cmd),
            sel_other: take!(sel_other),
            sel_map: take!(sel_map),
            sel_tl: take!(sel_tl),
            scenario_center: take!(scenario_center),
            scenario_yaw: take!(scenario_yaw),
            scenario_id: take!(scenario_id),
            target_object_id: take!(target_object_id),
            agent_object_id: take!(agent_object_id),
        }
    }

    /// Maps a target-frame point `p` of target `t` of scene `s` (model output) back to the
    /// world frame: scene frame p_s = R p + ref_pos, then world p_w = R(scenario_yaw) p_s +
    /// scenario_center (float64 products and sums, README 3.5). As the reference's submission
    /// writer (hptr `SubWOMD`), the cos / sin of the scene yaw are float32 values widened to
    /// float64.
    pub fn to_world(&self, s: usize, t: usize, p: [f64; 2]) -> [f64; 2] {
        let i = s * self.inputs.n_target + t;
        let r = &self.ref_rot[i * 4..i * 4 + 4];
        let (r00, r01, r10, r11) = (r[0] as f64, r[1] as f64, r[2] as f64, r[3] as f64);
        let sx = p[0] * r00 + p[1] * r01 + self.ref_pos[i * 2] as f64;
        let sy = p[0] * r10 + p[1] * r11 + self.ref_pos[i * 2 + 1] as f64;
        let (c, sn) = cos_sin(self.scenario_yaw[s]);
        let (c, sn) = (c as f64, sn as f64);
        [
            sx * c - sy * sn + self.scenario_center[s * 2] as f64,
            sx * sn + sy * c + self.scenario_center[s * 2 + 1] as f64,
        ]
    }

    /// Scene `s` as the file of README 3.2 (S = 1), plus the network's forward names
    /// (`target_valid`, ..., `ref_idx`, `gt_pos`: the fixture `b-inputs` layout that
    /// `redmotion infer --variant b` reads), so that the same file feeds both the comparison
    /// and the network. `s` must be below [`BBatch::size`].
    pub fn scene_file(&self, s: usize) -> TensorFile {
        let one = self.rows(s..s + 1);
        let x = &one.inputs;
        let t = N_TARGET;
        let h = N_HIST;
        let mut f = TensorFile::default();
        let inputs = [
            (
                "target_valid",
                Array::bool(&[1, t, h], x.target_valid.clone()),
            ),
            (
                "target_type",
                Array::bool(&[1, t, 3], x.target_type.clone()),
            ),
            (
                "target_attr",
                Array::f32(&[1, t, h, AGENT_ATTR], x.target_attr.clone()),
            ),
            (
                "other_valid",
                Array::bool(&[1, t, N_OTHER, h], x.other_valid.clone()),
            ),
            (
                "other_attr",
                Array::f32(&[1, t, N_OTHER, h, AGENT_ATTR], x.other_attr.clone()),
            ),
            (
                "map_valid",
                Array::bool(&[1, t, N_MAP, N_PL_NODE], x.map_valid.clone()),
            ),
            (
                "map_attr",
                Array::f32(&[1, t, N_MAP, N_PL_NODE, MAP_ATTR], x.map_attr.clone()),
            ),
            (
                "tl_valid",
                Array::bool(&[1, t, h, N_TL], x.tl_valid.clone()),
            ),
            (
                "tl_attr",
                Array::f32(&[1, t, h, N_TL, TL_ATTR], x.tl_attr.clone()),
            ),
        ];
        for (name, a) in inputs {
            f.insert(format!("input/{name}"), a.clone());
            f.insert(name, a);
        }
        let refs = [
            ("pos", Array::f32(&[1, t, 1, 2], one.ref_pos.clone())),
            ("rot", Array::f32(&[1, t, 2, 2], one.ref_rot.clone())),
            ("idx", Array::i64(&[1, t], one.ref_idx.clone())),
            ("role", Array::bool(&[1, t, 3], one.ref_role.clone())),
            ("type", Array::bool(&[1, t, 3], one.ref_type.clone())),
        ];
        for (name, a) in refs {
            f.insert(format!("ref/{name}"), a.clone());
            f.insert(format!("ref_{name}"), a);
        }
        let valid = Array::bool(&[1, t, N_FUTURE], one.gt_valid.clone());
        f.insert("gt/valid", valid.clone());
        f.insert("gt_valid", valid);
        f.insert("ref/idx_n", Array::i64(&[1], vec![N_AGENT as i64]));
        f.insert("ref_idx_n", Array::i64(&[], vec![N_AGENT as i64]));
        let gts = [
            ("pos", Array::f32(&[1, t, N_FUTURE, 2], one.gt_pos.clone())),
            ("vel", Array::f32(&[1, t, N_FUTURE, 2], one.gt_vel.clone())),
            ("spd", Array::f32(&[1, t, N_FUTURE, 1], one.gt_spd.clone())),
            (
                "yaw_bbox",
                Array::f32(&[1, t, N_FUTURE, 1], one.gt_yaw_bbox.clone()),
            ),
            ("cmd", Array::bool(&[1, t, N_CMD], one.gt_cmd.clone())),
        ];
        for (name, a) in gts {
            f.insert(format!("gt/{name}"), a.clone());
            f.insert(format!("gt_{name}"), a);
        }
        let sels = [
            ("target_indices", Array::i64(&[1, t], one.ref_idx.clone())),
            (
                "other_indices",
                Array::i64(&[1, t, N_OTHER], one.sel_other.clone()),
            ),
            (
                "map_indices",
                Array::i64(&[1, t, N_MAP], one.sel_map.clone()),
            ),
            (
                "tl_indices",
                Array::i64(&[1, t, h, N_TL], one.sel_tl.clone()),
            ),
        ];
        for (name, a) in sels {
            f.insert(format!("sel/{name}"), a);
        }
        let (center, yaw) = (&one.scenario_center, one.scenario_yaw[0]);
        f.insert("meta/scenario_center", Array::f32(&[2], center.clone()));
        f.insert("meta/scenario_yaw", Array::f32(&[1], vec![yaw]));
        f.insert(
            "meta/agent_object_id",
            Array::i64(&[one.agent_object_id.len()], one.agent_object_id.clone()),
        );
        f.insert(
            "meta/target_object_id",
            Array::i64(&[1, t], one.target_object_id.clone()),
        );
        f.metadata
            .insert("scenario_id".into(), one.scenario_id[0].clone());
        f.metadata.insert(
            "scenario_center".into(),
            format!("[{}, {}]", center[0], center[1]),
        );
        f.metadata.insert("scenario_yaw".into(), yaw.to_string());
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-scene batch at the reference sizes whose every entry names its scene `s` (so
    /// that a row slip shows).
    fn tagged(s: usize, id: &str) -> BBatch {
        let mut b = BBatch::one_scene(
            id.into(),
            [s as f32, 0.0],
            0.1 * s as f32,
            vec![s as i64; 64],
        );
        let (t, h) = (N_TARGET, N_HIST);
        let (f, v, i) = (s as f32, s.is_multiple_of(2), s as i64);
        let x = &mut b.inputs;
        x.target_valid = vec![v; t * h];
        x.target_type = vec![v; t * 3];
        x.target_attr = vec![f; t * h * AGENT_ATTR];
        x.other_valid = vec![v; t * N_OTHER * h];
        x.other_attr = vec![f; t * N_OTHER * h * AGENT_ATTR];
        x.map_valid = vec![v; t * N_MAP * N_PL_NODE];
        x.map_attr = vec![f; t * N_MAP * N_PL_NODE * MAP_ATTR];
        x.tl_valid = vec![v; t * h * N_TL];
        x.tl_attr = vec![f; t * h * N_TL * TL_ATTR];
        b.ref_pos = vec![f; t * 2];
        b.ref_rot = [1.0, 0.0, 0.0, 1.0].repeat(t);
        b.ref_idx = vec![i; t];
        b.ref_role = vec![v; t * 3];
        b.ref_type = vec![v; t * 3];
        b.gt_valid = vec![v; t * N_FUTURE];
        b.gt_pos = vec![f; t * N_FUTURE * 2];
        b.gt_vel = vec![f; t * N_FUTURE * 2];
        b.gt_spd = vec![f; t * N_FUTURE];
        b.gt_yaw_bbox = vec![f; t * N_FUTURE];
        b.gt_cmd = vec![v; t * N_CMD];
        b.sel_other = vec![i; t * N_OTHER];
        b.sel_map = vec![i; t * N_MAP];
        b.sel_tl = vec![i; t * h * N_TL];
        b.target_object_id = vec![i; t];
        b
    }

    #[test]
    fn concat_then_rows_gives_back_each_scene() {
        let parts: Vec<BBatch> = (0..3).map(|s| tagged(s, &format!("scene-{s}"))).collect();
        let refs: Vec<&BBatch> = parts.iter().collect();
        let all = BBatch::concat(&refs);
        assert_eq!(all.size(), 3);
        assert_eq!(all.inputs.n_batch(), 24);
        assert_eq!(all.scenario_id, ["scene-0", "scene-1", "scene-2"]);
        for (s, part) in parts.iter().enumerate() {
            assert_eq!(&all.rows(s..s + 1), part, "scene {s}");
        }
        assert_eq!(all.rows(1..3), BBatch::concat(&refs[1..]));
    }

    #[test]
    fn to_world_uses_each_scenes_frame() {
        let parts = [tagged(0, "a"), tagged(2, "b")];
        let all = BBatch::concat(&[&parts[0], &parts[1]]);
        for t in [0, 7] {
            assert_eq!(
                all.to_world(1, t, [1.5, -2.0]),
                parts[1].to_world(0, t, [1.5, -2.0])
            );
            assert_eq!(
                all.to_world(0, t, [1.5, -2.0]),
                parts[0].to_world(0, t, [1.5, -2.0])
            );
        }
        // Scene 1: ref_pos (2, 2), centre (2, 0), yaw 0.2 with float32 cos / sin.
        let (c, s) = cos_sin(0.2);
        let (c, s) = (c as f64, s as f64);
        let w = all.to_world(1, 3, [1.0, 0.0]);
        assert_eq!(w, [3.0 * c - 2.0 * s + 2.0, 3.0 * s + 2.0 * c]);
    }

    #[test]
    fn scene_file_writes_the_chosen_scene() {
        let all = BBatch::concat(&[&tagged(0, "a"), &tagged(1, "b")]);
        let f = all.scene_file(1);
        assert_eq!(f.metadata["scenario_id"], "b");
        assert_eq!(f.tensors["target_attr"].shape, [1, 8, 11, 26]);
        assert_eq!(f.tensors["target_attr"], f.tensors["input/target_attr"]);
        assert_eq!(
            f.tensors["meta/scenario_center"],
            Array::f32(&[2], vec![1.0, 0.0])
        );
        assert_eq!(
            f.tensors["sel/tl_indices"],
            Array::i64(&[1, 8, 11, 24], vec![1; 8 * 11 * 24])
        );
    }
}

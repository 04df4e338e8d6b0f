//! What a Mobile ALOHA session records (SPEC §4): the joint names of `observation.state`,
//! `observation.velocity`, `observation.effort` and `action` (from the arm model), the base twist, one
//! video feature per camera and lerobot's five default features. The feature names written must not
//! change: existing datasets are appended to only when they match.
//! May not touch: files (this is the feature list only; `dataset` writes it).

use crate::dataset::meta::{Feature, Features};
use crate::dataset::video::video_feature;
use crate::dataset::VideoConfig;
use crate::kinematics::ArmModel;

/// Per arm the model's six joints then the gripper, left arm first (`left_waist` … `right_gripper`).
pub fn joint_names(arm: &ArmModel) -> Vec<String> {
    ["left", "right"]
        .iter()
        .flat_map(|side| {
            arm.joint_names
                .iter()
                .map(String::as_str)
                .chain(["gripper"])
                .map(move |j| format!("{side}_{j}"))
        })
        .collect()
}

pub fn float_feature(names: Vec<String>) -> Feature {
    Feature {
        dtype: "float32".into(),
        shape: vec![names.len()],
        names: serde_json::json!(names),
        info: None,
        ..Default::default()
    }
}

/// The recorded features for a Mobile ALOHA with `arm` on both sides, cameras in `cameras` order.
pub fn robot_features(
    arm: &ArmModel,
    cameras: &[(String, u32, u32)],
    fps: u32,
    video: &VideoConfig,
) -> Features {
    let joints = joint_names(arm);
    let mut f = vec![
        (
            "observation.state".to_string(),
            float_feature(joints.clone()),
        ),
        (
            "observation.velocity".to_string(),
            float_feature(joints.clone()),
        ),
        (
            "observation.effort".to_string(),
            float_feature(joints.clone()),
        ),
        ("action".to_string(), float_feature(joints)),
        (
            "observation.base_cmd".to_string(),
            float_feature(vec!["linear_x".into(), "angular_z".into()]),
        ),
        (
            "observation.base_odom".to_string(),
            float_feature(vec!["linear_x".into(), "angular_z".into()]),
        ),
        (
            TELEOP_KEY.to_string(),
            float_feature(crate::runtime::record::teleop_names()),
        ),
    ];
    for (name, w, h) in cameras {
        f.push((camera_key(name), video_feature(*w, *h, fps, video)));
    }
    f.push(("timestamp".into(), scalar("float32")));
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        f.push((k.into(), scalar("int64")));
    }
    f.into_iter().collect()
}

/// The teleop telemetry feature (`runtime::record::teleop_names`); datasets recorded before it existed
/// are appended to without it.
pub const TELEOP_KEY: &str = "observation.teleop";

pub fn camera_key(camera: &str) -> String {
    format!("observation.images.{camera}")
}

fn scalar(dtype: &str) -> Feature {
    Feature {
        dtype: dtype.into(),
        shape: vec![1],
        names: serde_json::Value::Null,
        info: None,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_names_per_spec() {
        let n = joint_names(&ArmModel::vx300s());
        assert_eq!(n.len(), 14);
        assert_eq!(n[0], "left_waist");
        assert_eq!(n[6], "left_gripper");
        assert_eq!(n[13], "right_gripper");
        // Byte-identical to the names every recorded dataset carries.
        let spelled: Vec<String> = ["left", "right"]
            .iter()
            .flat_map(|s| {
                [
                    "waist",
                    "shoulder",
                    "elbow",
                    "forearm_roll",
                    "wrist_angle",
                    "wrist_rotate",
                    "gripper",
                ]
                .map(|j| format!("{s}_{j}"))
            })
            .collect();
        assert_eq!(n, spelled);
    }
}

//! The ROS 2 message types the backend speaks, laid out field for field as their .msg files so that
//! CDR (de)serialisation through serde matches rclpy byte for byte. Plain data.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// builtin_interfaces/Time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// The wall clock now, as ROS stamps it.
    pub fn now() -> Time {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Time {
            sec: d.as_secs() as i32,
            nanosec: d.subsec_nanos(),
        }
    }
}

/// std_msgs/Header.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// sensor_msgs/JointState.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

/// geometry_msgs/Vector3 (also Point: same layout).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/Quaternion.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// geometry_msgs/Twist.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// geometry_msgs/Pose.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// geometry_msgs/PoseStamped (a tracker sensor's pose: vrpn_mocap, a Polhemus bridge, a VR bridge).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// geometry_msgs/Wrench.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    pub force: Vector3,
    pub torque: Vector3,
}

/// geometry_msgs/WrenchStamped (a wrist force/torque sensor, offset- and gravity-compensated by its
/// driver).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    pub header: Header,
    pub wrench: Wrench,
}

/// float64[36] as 6x6: serde derives arrays only up to 32; the CDR bytes are identical.
pub type Covariance = [[f64; 6]; 6];

/// geometry_msgs/PoseWithCovariance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

/// geometry_msgs/TwistWithCovariance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// nav_msgs/Odometry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

impl Odometry {
    /// Heading (rad) from the pose quaternion (rotation about z).
    pub fn yaw(&self) -> f64 {
        let q = self.pose.pose.orientation;
        (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    }
}

/// sensor_msgs/Image.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    pub data: Bytes,
}

/// sensor_msgs/Joy.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Joy {
    pub header: Header,
    pub axes: Vec<f32>,
    pub buttons: Vec<i32>,
}

/// sensor_msgs/JoyFeedback: what the ROS 2 joy node's `joy/set_feedback` takes (type 1 = rumble, id 0,
/// intensity 0..=1; it plays each message for up to 1 s, so a pattern sends its own zeros).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct JoyFeedback {
    #[serde(rename = "type")]
    pub kind: u8,
    pub id: u8,
    pub intensity: f32,
}

impl JoyFeedback {
    pub const TYPE_RUMBLE: u8 = 1;

    /// The one rumble motor the joy node drives, at `intensity` (clamped to 0..=1, NaN as 0).
    pub fn rumble(intensity: f32) -> JoyFeedback {
        JoyFeedback {
            kind: Self::TYPE_RUMBLE,
            id: 0,
            intensity: if intensity.is_finite() {
                intensity.clamp(0.0, 1.0)
            } else {
                0.0
            },
        }
    }
}

/// sensor_msgs/JoyFeedbackArray: what ROS 1's joy_linux (and bridges written for it) take.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JoyFeedbackArray {
    pub array: Vec<JoyFeedback>,
}

/// interbotix_xs_msgs/JointGroupCommand.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointGroupCommand {
    pub name: String,
    pub cmd: Vec<f32>,
}

/// interbotix_xs_msgs/JointSingleCommand.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointSingleCommand {
    pub name: String,
    pub cmd: f32,
}

/// `uint8[]` read and written as one block (serde's default goes element by element: ~1 M calls per
/// 640x480 frame).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Bytes(pub Vec<u8>);

impl Serialize for Bytes {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(&self.0)
    }
}

impl<'de> Deserialize<'de> for Bytes {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Bytes;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a byte sequence")
            }
            fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Bytes, E> {
                Ok(Bytes(v.to_vec()))
            }
            fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Bytes, E> {
                Ok(Bytes(v))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<Bytes, A::Error> {
                let mut v = Vec::with_capacity(a.size_hint().unwrap_or(0));
                while let Some(b) = a.next_element::<u8>()? {
                    v.push(b);
                }
                Ok(Bytes(v))
            }
        }
        d.deserialize_byte_buf(V)
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageError {
    #[error("unsupported image encoding {0:?} (use rgb8, bgr8, rgba8, bgra8 or mono8)")]
    Encoding(String),
    #[error("image {width}x{height} step {step} needs {need} bytes, got {got}")]
    Size {
        width: u32,
        height: u32,
        step: u32,
        need: usize,
        got: usize,
    },
}

/// Any supported encoding and row stride to tightly packed rgb8.
pub fn to_rgb8(img: &Image) -> Result<Vec<u8>, ImageError> {
    let (channels, order): (usize, [usize; 3]) = match img.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" | "8UC1" => (1, [0, 0, 0]),
        other => return Err(ImageError::Encoding(other.to_string())),
    };
    let (w, h) = (img.width as usize, img.height as usize);
    let row = w * channels;
    let step = img.step as usize;
    let need = if h == 0 { 0 } else { step * (h - 1) + row };
    if step < row || img.data.0.len() < need {
        return Err(ImageError::Size {
            width: img.width,
            height: img.height,
            step: img.step,
            need,
            got: img.data.0.len(),
        });
    }
    let data = &img.data.0;
    if channels == 3 && order == [0, 1, 2] && step == row {
        return Ok(data[..row * h].to_vec());
    }
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        let line = &data[y * step..y * step + row];
        for px in line.chunks_exact(channels) {
            out.extend_from_slice(&[px[order[0]], px[order[1]], px[order[2]]]);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> Image {
        Image {
            encoding: encoding.into(),
            width: w,
            height: h,
            step,
            data: Bytes(data),
            ..Image::default()
        }
    }

    #[test]
    fn bgr8_and_padded_rows_become_packed_rgb8() {
        // 2x2 bgr8 with one padding byte per row.
        let img = image(
            "bgr8",
            2,
            2,
            7,
            vec![3, 2, 1, 6, 5, 4, 99, 9, 8, 7, 12, 11, 10, 99],
        );
        assert_eq!(
            to_rgb8(&img).unwrap(),
            vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
        );
        let img = image("rgb8", 1, 2, 3, vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(to_rgb8(&img).unwrap(), vec![1, 2, 3, 4, 5, 6]);
        let img = image("bgra8", 1, 1, 4, vec![3, 2, 1, 255]);
        assert_eq!(to_rgb8(&img).unwrap(), vec![1, 2, 3]);
        let img = image("mono8", 2, 1, 2, vec![7, 9]);
        assert_eq!(to_rgb8(&img).unwrap(), vec![7, 7, 7, 9, 9, 9]);
    }

    #[test]
    fn bad_images_are_errors_not_panics() {
        let short = image("rgb8", 2, 2, 6, vec![0; 11]);
        assert!(matches!(
            to_rgb8(&short),
            Err(ImageError::Size {
                need: 12,
                got: 11,
                ..
            })
        ));
        let narrow = image("rgb8", 2, 1, 5, vec![0; 6]);
        assert!(to_rgb8(&narrow).is_err());
        let enc = image("yuv422", 1, 1, 2, vec![0; 2]);
        assert_eq!(to_rgb8(&enc), Err(ImageError::Encoding("yuv422".into())));
    }

    #[test]
    fn odometry_yaw_from_quaternion() {
        let mut o = Odometry::default();
        let th: f64 = 0.7;
        o.pose.pose.orientation = Quaternion {
            x: 0.0,
            y: 0.0,
            z: (th / 2.0).sin(),
            w: (th / 2.0).cos(),
        };
        assert!((o.yaw() - th).abs() < 1e-12);
    }
}

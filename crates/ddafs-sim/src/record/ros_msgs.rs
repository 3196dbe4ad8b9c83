//! The standard ROS 2 messages ddafs reads from and writes to rosbag2 files, with their
//! CDR encoding ([`super::cdr`]) and their `ros2msg` definitions.
//!
//! Written by hand: the Rust crates that generate ROS 2 message types (`r2r`, `rclrs`,
//! `ros2-client`'s generators) need a ROS 2 installation or pull in a DDS stack, and
//! ddafs needs only these few types. The definitions follow ROS 2 Humble/Jazzy
//! (`visualization_msgs/msg/Marker` with its texture and mesh-file fields); their field
//! order and types are what the CDR layout depends on, and the Python `rosbags` library's
//! Humble type store is checked against them in `python/tests/test_rosbag.py`.
//!
//! [`schema_text`] gives a type's definition as rosbag2 stores it in an MCAP schema
//! (encoding `ros2msg`): the type's own definition, then each dependency after a line of 80
//! `=` and a line `MSG: package/Type`.

use super::cdr::{CdrError, CdrReader, CdrWriter};

/// A ROS 2 message ddafs encodes and decodes.
pub trait RosMessage: Sized {
    /// Its type name as rosbag2 stores it, e.g. `geometry_msgs/msg/WrenchStamped`.
    const TYPE: &'static str;
    /// Appends its fields to `w`.
    fn write(&self, w: &mut CdrWriter);
    /// Reads its fields from `r`.
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;

    /// The message as CDR_LE bytes, with the encapsulation header.
    fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.finish()
    }

    /// A message from CDR bytes; trailing bytes beyond the padding to 4 are refused.
    fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let m = Self::read(&mut r)?;
        if r.remaining() > 3 {
            return Err(CdrError {
                field: Self::TYPE.into(),
                offset: bytes.len() - r.remaining(),
                reason: format!(
                    "{} bytes left after the message (another type's message?)",
                    r.remaining()
                ),
            });
        }
        Ok(m)
    }
}

/// `builtin_interfaces/msg/Time` (and `Duration`): seconds and nanoseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// A time from nanoseconds (seconds saturate at `i32::MAX`).
    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000).min(i32::MAX as u64) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since 0; `None` for a negative time or nanoseconds of 1e9 or more.
    pub fn to_nanos(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + u64::from(self.nanosec))
    }

    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>, field: &str) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32(field)?,
            nanosec: r.u32(field)?,
        })
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

impl Header {
    /// A header at `ns` nanoseconds in `frame`.
    pub fn new(ns: u64, frame: &str) -> Self {
        Self {
            stamp: Time::from_nanos(ns),
            frame_id: frame.into(),
        }
    }

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r, "header.stamp")?,
            frame_id: r.string("header.frame_id")?,
        })
    }
}

/// `geometry_msgs/msg/Vector3` and `geometry_msgs/msg/Point` (the same layout).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl Vector3 {
    /// (x, y, z).
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }

    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }

    fn read(r: &mut CdrReader<'_>, field: &str) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64(field)?,
            y: r.f64(field)?,
            z: r.f64(field)?,
        })
    }
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self::yaw(0.0)
    }
}

impl Quaternion {
    /// A rotation by `yaw` about +z.
    pub fn yaw(yaw: f64) -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: (0.5 * yaw).sin(),
            w: (0.5 * yaw).cos(),
        }
    }

    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }

    fn read(r: &mut CdrReader<'_>, field: &str) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64(field)?,
            y: r.f64(field)?,
            z: r.f64(field)?,
            w: r.f64(field)?,
        })
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// A planar pose at height `z`.
    pub fn planar(x: f64, y: f64, z: f64, yaw: f64) -> Self {
        Self {
            position: Vector3::new(x, y, z),
            orientation: Quaternion::yaw(yaw),
        }
    }

    fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }

    fn read(r: &mut CdrReader<'_>, field: &str) -> Result<Self, CdrError> {
        Ok(Self {
            position: Vector3::read(r, field)?,
            orientation: Quaternion::read(r, field)?,
        })
    }
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WrenchStamped {
    /// Stamp and sensor frame.
    pub header: Header,
    /// Force, N.
    pub force: Vector3,
    /// Torque, N m.
    pub torque: Vector3,
}

impl RosMessage for WrenchStamped {
    const TYPE: &'static str = "geometry_msgs/msg/WrenchStamped";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.force.write(w);
        self.torque.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            force: Vector3::read(r, "wrench.force")?,
            torque: Vector3::read(r, "wrench.torque")?,
        })
    }
}

/// `geometry_msgs/msg/TransformStamped`: `child_frame_id` in `header.frame_id`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl TransformStamped {
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.translation.write(w);
        self.rotation.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string("child_frame_id")?,
            translation: Vector3::read(r, "transform.translation")?,
            rotation: Quaternion::read(r, "transform.rotation")?,
        })
    }
}

/// `tf2_msgs/msg/TFMessage` (on `/tf` and `/tf_static`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    fn write(&self, w: &mut CdrWriter) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.write(w);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let n = r.seq_len("transforms", 64)?;
        let mut transforms = Vec::with_capacity(n);
        for _ in 0..n {
            transforms.push(TransformStamped::read(r)?);
        }
        Ok(Self { transforms })
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: Pose::read(r, "pose")?,
        })
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`: covariance row-major over (x, y, z,
/// rotation about x, y, z).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
    /// 6 × 6 covariance, row-major.
    pub covariance: [f64; 36],
}

impl RosMessage for PoseWithCovarianceStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovarianceStamped";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
        for v in self.covariance {
            w.f64(v);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let pose = Pose::read(r, "pose.pose")?;
        let mut covariance = [0.0; 36];
        for c in &mut covariance {
            *c = r.f64("pose.covariance")?;
        }
        Ok(Self {
            header,
            pose,
            covariance,
        })
    }
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColorRgba {
    /// Red, 0 to 1.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Alpha.
    pub a: f32,
}

impl ColorRgba {
    /// A colour.
    pub fn new(r: f32, g: f32, b: f32, a: f32) -> Self {
        Self { r, g, b, a }
    }
    fn write(&self, w: &mut CdrWriter) {
        for v in [self.r, self.g, self.b, self.a] {
            w.f32(v);
        }
    }
    fn read(r: &mut CdrReader<'_>, field: &str) -> Result<Self, CdrError> {
        Ok(Self {
            r: r.f32(field)?,
            g: r.f32(field)?,
            b: r.f32(field)?,
            a: r.f32(field)?,
        })
    }
}

/// `visualization_msgs/msg/Marker` (Humble/Jazzy). The texture, UV coordinates and mesh
/// file are written empty and skipped on reading.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Marker {
    /// Stamp and frame.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// `ARROW` 0, `CUBE` 1, `SPHERE` 2, `LINE_LIST` 5, `SPHERE_LIST` 7, `TRIANGLE_LIST` 11, …
    pub kind: i32,
    /// `ADD` 0, `DELETE` 2, `DELETEALL` 3.
    pub action: i32,
    /// Pose in the frame.
    pub pose: Pose,
    /// Scale (line width in x for lines).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// Lifetime (0: forever).
    pub lifetime: Time,
    /// Keep the marker in its frame as the frame moves.
    pub frame_locked: bool,
    /// Points of lists, lines and triangles.
    pub points: Vec<Vector3>,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<ColorRgba>,
    /// Text of a text marker.
    pub text: String,
}

/// Marker types and actions of `visualization_msgs/msg/Marker`.
pub mod marker {
    /// An arrow.
    pub const ARROW: i32 = 0;
    /// A box.
    pub const CUBE: i32 = 1;
    /// A sphere.
    pub const SPHERE: i32 = 2;
    /// Pairs of points, each a segment.
    pub const LINE_LIST: i32 = 5;
    /// A sphere per point.
    pub const SPHERE_LIST: i32 = 7;
    /// Triples of points, each a triangle.
    pub const TRIANGLE_LIST: i32 = 11;
    /// Add or modify.
    pub const ADD: i32 = 0;
    /// Delete every marker.
    pub const DELETEALL: i32 = 3;
}

impl Marker {
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.kind);
        w.i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        self.lifetime.write(w);
        w.bool(self.frame_locked);
        w.seq_len(self.points.len());
        for p in &self.points {
            p.write(w);
        }
        w.seq_len(self.colors.len());
        for c in &self.colors {
            c.write(w);
        }
        w.string(""); // texture_resource
        Header::default().write(w); // texture.header
        w.string(""); // texture.format
        w.bytes(&[]); // texture.data
        w.seq_len(0); // uv_coordinates
        w.string(&self.text);
        w.string(""); // mesh_resource
        w.string(""); // mesh_file.filename
        w.bytes(&[]); // mesh_file.data
        w.bool(false); // mesh_use_embedded_materials
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let ns = r.string("ns")?;
        let id = r.i32("id")?;
        let kind = r.i32("type")?;
        let action = r.i32("action")?;
        let pose = Pose::read(r, "pose")?;
        let scale = Vector3::read(r, "scale")?;
        let color = ColorRgba::read(r, "color")?;
        let lifetime = Time::read(r, "lifetime")?;
        let frame_locked = r.bool("frame_locked")?;
        let n = r.seq_len("points", 24)?;
        let mut points = Vec::with_capacity(n);
        for _ in 0..n {
            points.push(Vector3::read(r, "points")?);
        }
        let n = r.seq_len("colors", 16)?;
        let mut colors = Vec::with_capacity(n);
        for _ in 0..n {
            colors.push(ColorRgba::read(r, "colors")?);
        }
        r.string("texture_resource")?;
        Header::read(r)?;
        r.string("texture.format")?;
        r.bytes("texture.data")?;
        let n = r.seq_len("uv_coordinates", 8)?;
        for _ in 0..n {
            r.f32("uv_coordinates")?;
            r.f32("uv_coordinates")?;
        }
        let text = r.string("text")?;
        r.string("mesh_resource")?;
        r.string("mesh_file.filename")?;
        r.bytes("mesh_file.data")?;
        r.bool("mesh_use_embedded_materials")?;
        Ok(Self {
            header,
            ns,
            id,
            kind,
            action,
            pose,
            scale,
            color,
            lifetime,
            frame_locked,
            points,
            colors,
            text,
        })
    }
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

impl RosMessage for MarkerArray {
    const TYPE: &'static str = "visualization_msgs/msg/MarkerArray";
    fn write(&self, w: &mut CdrWriter) {
        w.seq_len(self.markers.len());
        for m in &self.markers {
            m.write(w);
        }
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let n = r.seq_len("markers", 100)?;
        let mut markers = Vec::with_capacity(n);
        for _ in 0..n {
            markers.push(Marker::read(r)?);
        }
        Ok(Self { markers })
    }
}

/// `sensor_msgs/msg/PointField`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointField {
    /// Name.
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// `FLOAT32` = 7, `FLOAT64` = 8, …
    pub datatype: u8,
    /// Elements.
    pub count: u32,
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud2 {
    /// Stamp and frame.
    pub header: Header,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The fields of a point.
    pub fields: Vec<PointField>,
    /// Big-endian data.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    pub data: Vec<u8>,
    /// No invalid points.
    pub is_dense: bool,
}

impl RosMessage for PointCloud2 {
    const TYPE: &'static str = "sensor_msgs/msg/PointCloud2";
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            w.string(&f.name);
            w.u32(f.offset);
            w.u8(f.datatype);
            w.u32(f.count);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.bytes(&self.data);
        w.bool(self.is_dense);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read(r)?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let n = r.seq_len("fields", 13)?;
        let mut fields = Vec::with_capacity(n);
        for _ in 0..n {
            fields.push(PointField {
                name: r.string("fields.name")?,
                offset: r.u32("fields.offset")?,
                datatype: r.u8("fields.datatype")?,
                count: r.u32("fields.count")?,
            });
        }
        Ok(Self {
            header,
            height,
            width,
            fields,
            is_bigendian: r.bool("is_bigendian")?,
            point_step: r.u32("point_step")?,
            row_step: r.u32("row_step")?,
            data: r.bytes("data")?,
            is_dense: r.bool("is_dense")?,
        })
    }
}

/// `std_msgs/msg/Bool`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BoolMsg {
    /// The value.
    pub data: bool,
}

impl RosMessage for BoolMsg {
    const TYPE: &'static str = "std_msgs/msg/Bool";
    fn write(&self, w: &mut CdrWriter) {
        w.bool(self.data);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            data: r.bool("data")?,
        })
    }
}

/// `std_msgs/msg/String`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

impl RosMessage for StringMsg {
    const TYPE: &'static str = "std_msgs/msg/String";
    fn write(&self, w: &mut CdrWriter) {
        w.string(&self.data);
    }
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            data: r.string("data")?,
        })
    }
}

/// The `ros2msg` text of one type without its dependencies (`pkg/msg/Type`).
fn own_definition(name: &str) -> Option<&'static str> {
    Some(match name {
        "builtin_interfaces/msg/Time" | "builtin_interfaces/msg/Duration" => {
            "int32 sec\nuint32 nanosec\n"
        }
        "std_msgs/msg/Header" => "builtin_interfaces/Time stamp\nstring frame_id\n",
        "std_msgs/msg/ColorRGBA" => "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        "std_msgs/msg/Bool" => "bool data\n",
        "std_msgs/msg/String" => "string data\n",
        "geometry_msgs/msg/Vector3" | "geometry_msgs/msg/Point" => {
            "float64 x\nfloat64 y\nfloat64 z\n"
        }
        "geometry_msgs/msg/Quaternion" => "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        "geometry_msgs/msg/Wrench" => "Vector3 force\nVector3 torque\n",
        "geometry_msgs/msg/WrenchStamped" => "std_msgs/Header header\nWrench wrench\n",
        "geometry_msgs/msg/Transform" => "Vector3 translation\nQuaternion rotation\n",
        "geometry_msgs/msg/TransformStamped" => {
            "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
        }
        "tf2_msgs/msg/TFMessage" => "geometry_msgs/TransformStamped[] transforms\n",
        "geometry_msgs/msg/Pose" => "Point position\nQuaternion orientation\n",
        "geometry_msgs/msg/PoseStamped" => "std_msgs/Header header\nPose pose\n",
        "geometry_msgs/msg/PoseWithCovariance" => "Pose pose\nfloat64[36] covariance\n",
        "geometry_msgs/msg/PoseWithCovarianceStamped" => {
            "std_msgs/Header header\nPoseWithCovariance pose\n"
        }
        "sensor_msgs/msg/PointField" => concat!(
            "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n",
            "uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\n",
            "string name\nuint32 offset\nuint8 datatype\nuint32 count\n"
        ),
        "sensor_msgs/msg/PointCloud2" => concat!(
            "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n",
            "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n"
        ),
        "sensor_msgs/msg/CompressedImage" => {
            "std_msgs/Header header\nstring format\nuint8[] data\n"
        }
        "visualization_msgs/msg/UVCoordinate" => "float32 u\nfloat32 v\n",
        "visualization_msgs/msg/MeshFile" => "string filename\nuint8[] data\n",
        "visualization_msgs/msg/Marker" => concat!(
            "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n",
            "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n",
            "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n",
            "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n",
            "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n",
            "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n",
            "builtin_interfaces/Duration lifetime\nbool frame_locked\n",
            "geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n",
            "string texture_resource\nsensor_msgs/CompressedImage texture\n",
            "UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n",
            "MeshFile mesh_file\nbool mesh_use_embedded_materials\n"
        ),
        "visualization_msgs/msg/MarkerArray" => "Marker[] markers\n",
        _ => return None,
    })
}

/// The dependencies of a top-level type, in the order rosbag2 lists them (depth first).
fn dependencies(name: &str) -> &'static [&'static str] {
    const HEADER: [&str; 2] = ["std_msgs/msg/Header", "builtin_interfaces/msg/Time"];
    match name {
        "geometry_msgs/msg/WrenchStamped" => &[
            HEADER[0],
            HEADER[1],
            "geometry_msgs/msg/Wrench",
            "geometry_msgs/msg/Vector3",
        ],
        "tf2_msgs/msg/TFMessage" => &[
            "geometry_msgs/msg/TransformStamped",
            HEADER[0],
            HEADER[1],
            "geometry_msgs/msg/Transform",
            "geometry_msgs/msg/Vector3",
            "geometry_msgs/msg/Quaternion",
        ],
        "geometry_msgs/msg/PoseStamped" => &[
            HEADER[0],
            HEADER[1],
            "geometry_msgs/msg/Pose",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Quaternion",
        ],
        "geometry_msgs/msg/PoseWithCovarianceStamped" => &[
            HEADER[0],
            HEADER[1],
            "geometry_msgs/msg/PoseWithCovariance",
            "geometry_msgs/msg/Pose",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Quaternion",
        ],
        "sensor_msgs/msg/PointCloud2" => &[HEADER[0], HEADER[1], "sensor_msgs/msg/PointField"],
        "visualization_msgs/msg/MarkerArray" => &[
            "visualization_msgs/msg/Marker",
            HEADER[0],
            HEADER[1],
            "geometry_msgs/msg/Pose",
            "geometry_msgs/msg/Point",
            "geometry_msgs/msg/Quaternion",
            "geometry_msgs/msg/Vector3",
            "std_msgs/msg/ColorRGBA",
            "builtin_interfaces/msg/Duration",
            "sensor_msgs/msg/CompressedImage",
            "visualization_msgs/msg/UVCoordinate",
            "visualization_msgs/msg/MeshFile",
        ],
        _ => &[],
    }
}

/// The separator rosbag2 puts before each dependency's definition.
pub const SEPARATOR: &str =
    "================================================================================";

/// The full `ros2msg` schema text of `name` (`pkg/msg/Type`) as rosbag2 writes it: its
/// definition, then for each dependency a line of 80 `=`, `MSG: pkg/Type` and its
/// definition. `None` for a type ddafs does not know.
pub fn schema_text(name: &str) -> Option<String> {
    let mut s = own_definition(name)?.to_string();
    for d in dependencies(name) {
        let short = d.replacen("/msg/", "/", 1);
        s += &format!("{SEPARATOR}\nMSG: {short}\n{}", own_definition(d)?);
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: RosMessage + PartialEq + std::fmt::Debug>(m: &T) {
        let b = m.encode();
        assert_eq!(&T::decode(&b).unwrap(), m, "{}", T::TYPE);
        // Every truncation is a named error, never a panic.
        for cut in 0..b.len().saturating_sub(3) {
            assert!(T::decode(&b[..cut]).is_err(), "{} cut at {cut}", T::TYPE);
        }
        assert!(schema_text(T::TYPE).is_some(), "{}", T::TYPE);
    }

    fn header() -> Header {
        Header::new(1_500_000_123, "table")
    }

    #[test]
    fn every_message_round_trips_and_refuses_truncation() {
        round_trip(&WrenchStamped {
            header: header(),
            force: Vector3::new(1.0, -2.0, 3.5),
            torque: Vector3::new(0.1, 0.2, -0.3),
        });
        let ts = TransformStamped {
            header: header(),
            child_frame_id: "tip".into(),
            translation: Vector3::new(0.5, 0.25, 0.05),
            rotation: Quaternion::yaw(0.3),
        };
        round_trip(&TfMessage {
            transforms: vec![ts.clone(), ts],
        });
        round_trip(&PoseStamped {
            header: header(),
            pose: Pose::planar(0.1, 0.2, 0.3, 0.4),
        });
        let mut covariance = [0.0; 36];
        covariance[0] = 1e-6;
        covariance[35] = 3e-4;
        round_trip(&PoseWithCovarianceStamped {
            header: header(),
            pose: Pose::planar(0.1, 0.2, 0.0, -0.4),
            covariance,
        });
        round_trip(&MarkerArray {
            markers: vec![
                Marker {
                    header: header(),
                    ns: "scene".into(),
                    id: 3,
                    kind: marker::LINE_LIST,
                    points: vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 1.0, 0.0)],
                    colors: vec![ColorRgba::new(1.0, 0.0, 0.0, 1.0)],
                    text: "x".into(),
                    frame_locked: true,
                    ..Default::default()
                },
                Marker::default(),
            ],
        });
        round_trip(&PointCloud2 {
            header: header(),
            height: 1,
            width: 2,
            fields: vec![PointField {
                name: "x".into(),
                offset: 0,
                datatype: 7,
                count: 1,
            }],
            is_bigendian: false,
            point_step: 4,
            row_step: 8,
            data: vec![1, 2, 3, 4, 5, 6, 7, 8],
            is_dense: true,
        });
        round_trip(&BoolMsg { data: true });
        round_trip(&StringMsg {
            data: "{\"a\": 1}".into(),
        });
    }

    #[test]
    fn a_wrench_stamped_has_the_bytes_the_cdr_spec_gives() {
        // XCDR1 little-endian: header 00 01 00 00; stamp.sec int32, stamp.nanosec uint32,
        // frame_id as uint32 length 3 (with the NUL) "ft\0", one byte of padding to align
        // the float64s at 8 from the end of the header (offset 16 there), then six float64.
        let m = WrenchStamped {
            header: Header {
                stamp: Time { sec: 2, nanosec: 5 },
                frame_id: "ft".into(),
            },
            force: Vector3::new(1.0, 0.0, -50.0),
            torque: Vector3::new(0.0, 0.5, 0.0),
        };
        let mut want: Vec<u8> = vec![0x00, 0x01, 0x00, 0x00];
        want.extend_from_slice(&[2, 0, 0, 0, 5, 0, 0, 0]);
        want.extend_from_slice(&[3, 0, 0, 0, b'f', b't', 0, 0]);
        for v in [1.0f64, 0.0, -50.0, 0.0, 0.5, 0.0] {
            want.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(m.encode(), want);
        assert_eq!(want.len(), 4 + 16 + 48);
        assert_eq!(
            &want[20..28],
            &[0, 0, 0, 0, 0, 0, 0xf0, 0x3f],
            "1.0 little-endian"
        );
    }

    #[test]
    fn another_types_bytes_are_refused() {
        let b = WrenchStamped::default().encode();
        let e = BoolMsg::decode(&b).unwrap_err();
        assert!(
            e.to_string().contains("bytes left after the message"),
            "{e}"
        );
        let e = WrenchStamped::decode(&BoolMsg { data: true }.encode()).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }

    #[test]
    fn schema_text_lists_dependencies_as_rosbag2_does() {
        let s = schema_text("geometry_msgs/msg/WrenchStamped").unwrap();
        assert!(s.starts_with("std_msgs/Header header\nWrench wrench\n"));
        assert!(s.contains(&format!("{SEPARATOR}\nMSG: std_msgs/Header\n")));
        assert!(s.contains("MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"));
        assert_eq!(SEPARATOR.len(), 80);
        assert!(schema_text("foo_msgs/msg/Nope").is_none());
    }
}

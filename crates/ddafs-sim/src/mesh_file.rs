//! Reading triangle meshes from files: STL (binary and ASCII, with `stl_io`) and Wavefront
//! OBJ (with `tobj`), into a validated [`ddafs_core::geometry::Mesh`]. File I/O lives here,
//! not in ddafs-core.
//!
//! Units are metres unless [`MeshReadOptions::scale`] says otherwise (`0.001` for a file in
//! millimetres). Vertices that are exactly equal are welded into one, so that a mesh whose
//! facets each repeat their corners (as STL stores them, or an OBJ split into groups) is
//! closed. Files above [`MAX_MESH_FILE_BYTES`] are refused before they are read.

use std::collections::HashMap;
use std::io::{BufReader, Cursor, Read};
use std::path::{Path, PathBuf};

use ddafs_core::geometry::{Mesh, Point3};
use ddafs_core::DdafsError;
use thiserror::Error;

/// The largest mesh file read, in bytes (binary STL: about 1.3 million triangles).
pub const MAX_MESH_FILE_BYTES: u64 = 64 << 20;

/// Every way reading a mesh file can fail. Each names the file.
#[derive(Debug, Error)]
pub enum MeshFileError {
    /// The file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_MESH_FILE_BYTES`].
    #[error("{}: {size} bytes exceeds the mesh file limit of {max} bytes", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size (or the bytes read before stopping).
        size: u64,
        /// The limit.
        max: u64,
    },
    /// The extension is neither `.stl` nor `.obj`.
    #[error("{}: unknown mesh format (expected a .stl or .obj file)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The file does not parse as its format.
    #[error("{}: not a valid {format} file: {reason}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// `"STL"` or `"OBJ"`.
        format: &'static str,
        /// What the parser met.
        reason: String,
    },
    /// The file parses, but its triangles are not a valid object mesh (open, inconsistent,
    /// degenerate, ...): the core's validation error.
    #[error("{}: {source}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The validation error, naming the defect.
        source: DdafsError,
    },
}

/// How to turn a file's coordinates into an object mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshReadOptions {
    /// Multiplies every coordinate (1: the file is in metres; 0.001: millimetres). Must be
    /// finite and positive.
    pub scale: f64,
    /// Translate the mesh along z so that its lowest vertex is on z = 0 (its resting base),
    /// instead of refusing a mesh that is not.
    pub place_on_base: bool,
}

impl Default for MeshReadOptions {
    fn default() -> Self {
        Self {
            scale: 1.0,
            place_on_base: false,
        }
    }
}

/// Reads an STL or OBJ file (by its extension, case-insensitive) into a validated mesh.
pub fn read_mesh(path: &Path, options: &MeshReadOptions) -> Result<Mesh, MeshFileError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let format = match ext.as_deref() {
        Some("stl") => Format::Stl,
        Some("obj") => Format::Obj,
        _ => {
            return Err(MeshFileError::UnknownFormat {
                path: path.to_path_buf(),
            })
        }
    };
    let bytes = read_capped(path)?;
    match format {
        Format::Stl => mesh_from_stl(&bytes, options),
        Format::Obj => mesh_from_obj(&bytes, options),
    }
    .map_err(|e| e.with_path(path))
}

enum Format {
    Stl,
    Obj,
}

fn read_capped(path: &Path) -> Result<Vec<u8>, MeshFileError> {
    let io = |source| MeshFileError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    if let Ok(meta) = file.metadata() {
        if meta.len() > MAX_MESH_FILE_BYTES {
            return Err(MeshFileError::TooLarge {
                path: path.to_path_buf(),
                size: meta.len(),
                max: MAX_MESH_FILE_BYTES,
            });
        }
    }
    let mut bytes = Vec::new();
    // A file that grows while read (or a device) is still cut at the cap.
    file.take(MAX_MESH_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_MESH_FILE_BYTES {
        return Err(MeshFileError::TooLarge {
            path: path.to_path_buf(),
            size: bytes.len() as u64,
            max: MAX_MESH_FILE_BYTES,
        });
    }
    Ok(bytes)
}

/// A parse or validation failure before the path is known.
#[derive(Debug)]
pub enum BytesError {
    /// The bytes do not parse: the format and the parser's message.
    Parse(&'static str, String),
    /// The parsed triangles fail validation.
    Invalid(DdafsError),
}

impl BytesError {
    fn with_path(self, path: &Path) -> MeshFileError {
        match self {
            Self::Parse(format, reason) => MeshFileError::Parse {
                path: path.to_path_buf(),
                format,
                reason,
            },
            Self::Invalid(source) => MeshFileError::Invalid {
                path: path.to_path_buf(),
                source,
            },
        }
    }
}

impl std::fmt::Display for BytesError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Parse(format, reason) => write!(f, "not a valid {format} file: {reason}"),
            Self::Invalid(e) => write!(f, "{e}"),
        }
    }
}

/// Runs a third-party parser, turning a panic on hostile input into an error.
fn guarded<T>(
    format: &'static str,
    f: impl FnOnce() -> Result<T, String>,
) -> Result<T, BytesError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(reason)) => Err(BytesError::Parse(format, reason)),
        Err(_) => Err(BytesError::Parse(
            format,
            "the parser failed on this input".into(),
        )),
    }
}

/// An STL file's bytes (binary or ASCII) as a mesh.
///
/// Binary is recognised by its size (`84 + 50 × count` bytes, the count in the header),
/// whatever its 80-byte header says; otherwise the file must be ASCII (`solid ...`).
pub fn mesh_from_stl(bytes: &[u8], options: &MeshReadOptions) -> Result<Mesh, BytesError> {
    let binary = bytes.len() >= 84 && {
        let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        84 + 50 * count == bytes.len() as u64
    };
    let mut data = bytes.to_vec();
    if binary {
        // stl_io takes a header that starts with "solid " for ASCII: blank it.
        data[..5].copy_from_slice(b"     ");
    } else if !bytes.starts_with(b"solid") {
        return Err(BytesError::Parse(
            "STL",
            format!(
                "neither binary STL (size {} is not 84 + 50 × the triangle count) nor ASCII STL (no leading 'solid')",
                bytes.len()
            ),
        ));
    }
    let indexed = guarded("STL", || {
        stl_io::read_stl(&mut Cursor::new(data)).map_err(|e| e.to_string())
    })?;
    let vertices: Vec<[f64; 3]> = indexed
        .vertices
        .iter()
        .map(|v| [v[0] as f64, v[1] as f64, v[2] as f64])
        .collect();
    let mut triangles = Vec::with_capacity(indexed.faces.len());
    for f in &indexed.faces {
        let t = f.vertices;
        let idx = |k: usize| u32::try_from(k).unwrap_or(u32::MAX);
        triangles.push([idx(t[0]), idx(t[1]), idx(t[2])]);
    }
    build(vertices, triangles, options)
}

/// A Wavefront OBJ file's bytes as a mesh: every object and group, faces triangulated as
/// fans; materials, normals and texture coordinates ignored.
pub fn mesh_from_obj(bytes: &[u8], options: &MeshReadOptions) -> Result<Mesh, BytesError> {
    let load = tobj::LoadOptions {
        single_index: false,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let models = guarded("OBJ", || {
        let mut reader = BufReader::new(Cursor::new(bytes));
        tobj::load_obj_buf(&mut reader, &load, |_| Err(tobj::LoadError::OpenFileFailed))
            .map(|(models, _materials)| models)
            .map_err(|e| e.to_string())
    })?;
    let mut vertices: Vec<[f64; 3]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for m in &models {
        let base = vertices.len();
        let p = &m.mesh.positions;
        vertices.extend(p.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        for t in m.mesh.indices.chunks_exact(3) {
            let idx = |k: u32| u32::try_from(base + k as usize).unwrap_or(u32::MAX);
            triangles.push([idx(t[0]), idx(t[1]), idx(t[2])]);
        }
    }
    if triangles.is_empty() {
        return Err(BytesError::Parse("OBJ", "no faces".into()));
    }
    build(vertices, triangles, options)
}

/// Scales, welds exactly equal vertices, optionally rests on z = 0, and validates.
fn build(
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    options: &MeshReadOptions,
) -> Result<Mesh, BytesError> {
    let s = options.scale;
    if !(s.is_finite() && s > 0.0) {
        return Err(BytesError::Invalid(DdafsError::NonPositive {
            name: "scale",
            value: s,
        }));
    }
    if triangles.len() > ddafs_core::limits::MAX_MESH_TRIANGLES {
        return Err(BytesError::Invalid(DdafsError::LimitExceeded {
            name: "triangles".into(),
            value: triangles.len() as f64,
            limit: "MAX_MESH_TRIANGLES",
            max: ddafs_core::limits::MAX_MESH_TRIANGLES,
        }));
    }
    let mut welded: Vec<Point3> = Vec::with_capacity(vertices.len());
    let mut seen: HashMap<[u64; 3], u32> = HashMap::with_capacity(vertices.len());
    let mut remap = Vec::with_capacity(vertices.len());
    for v in &vertices {
        // +0.0 and −0.0 are the same point.
        let key = v.map(|c| (c + 0.0).to_bits());
        let id = *seen.entry(key).or_insert_with(|| {
            welded.push(Point3::new(v[0] * s, v[1] * s, v[2] * s));
            (welded.len() - 1) as u32
        });
        remap.push(id);
    }
    let triangles: Vec<[u32; 3]> = triangles
        .into_iter()
        .map(|t| t.map(|k| remap.get(k as usize).copied().unwrap_or(u32::MAX)))
        .collect();
    if options.place_on_base {
        let z0 = welded.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        if z0.is_finite() {
            welded.iter_mut().for_each(|p| p.z -= z0);
        }
    }
    Mesh::new(welded, triangles).map_err(BytesError::Invalid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddafs_core::geometry::MeshDefect;

    fn binary_stl(mesh: &Mesh, header: &[u8]) -> Vec<u8> {
        let mut out = vec![0u8; 80];
        out[..header.len()].copy_from_slice(header);
        out.extend((mesh.triangles().len() as u32).to_le_bytes());
        for t in mesh.triangles() {
            out.extend([0u8; 12]);
            for &k in t {
                let p = mesh.vertices()[k as usize];
                for c in [p.x, p.y, p.z] {
                    out.extend((c as f32).to_le_bytes());
                }
            }
            out.extend([0u8; 2]);
        }
        out
    }

    fn ascii_stl(mesh: &Mesh) -> String {
        let mut s = String::from("solid part\n");
        for t in mesh.triangles() {
            s += "facet normal 0 0 0\n outer loop\n";
            for &k in t {
                let p = mesh.vertices()[k as usize];
                s += &format!("  vertex {} {} {}\n", p.x, p.y, p.z);
            }
            s += " endloop\nendfacet\n";
        }
        s + "endsolid part\n"
    }

    fn obj(mesh: &Mesh) -> String {
        let mut s = String::from("# part\no part\n");
        for p in mesh.vertices() {
            s += &format!("v {} {} {}\n", p.x, p.y, p.z);
        }
        for t in mesh.triangles() {
            s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        s
    }

    #[test]
    fn stl_and_obj_round_trip_a_non_convex_part() {
        // Dimensions exact in f32, so that binary STL keeps them.
        let part = Mesh::l_bracket(0.125, 0.0625, 0.0625, 0.015625).unwrap();
        let opts = MeshReadOptions::default();
        for bytes in [
            binary_stl(&part, b"binary"),
            binary_stl(&part, b"solid but binary"),
            ascii_stl(&part).into_bytes(),
            obj(&part).into_bytes(),
        ] {
            let m = if bytes.starts_with(b"# part") {
                mesh_from_obj(&bytes, &opts)
            } else {
                mesh_from_stl(&bytes, &opts)
            }
            .unwrap();
            assert_eq!(m.triangles().len(), part.triangles().len());
            assert_eq!(m.vertices().len(), part.vertices().len());
            assert!((m.volume() - part.volume()).abs() < 1e-12);
        }
    }

    #[test]
    fn files_scale_rest_and_report_their_defects() {
        let dir = std::env::temp_dir().join(format!("ddafs-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let part = Mesh::cuboid(20.0, 10.0, 5.0).unwrap();
        // Millimetres, 3 mm above the plane: scaled and rested.
        let lifted = ascii_stl(&part)
            .lines()
            .map(|l| {
                if let Some(rest) = l.trim().strip_prefix("vertex ") {
                    let v: Vec<f64> = rest.split(' ').map(|c| c.parse().unwrap()).collect();
                    format!("vertex {} {} {}\n", v[0], v[1], v[2] + 3.0)
                } else {
                    format!("{l}\n")
                }
            })
            .collect::<String>();
        let path = dir.join("box.STL");
        std::fs::write(&path, &lifted).unwrap();
        let strict = read_mesh(
            &path,
            &MeshReadOptions {
                scale: 0.001,
                place_on_base: false,
            },
        );
        assert!(matches!(
            strict,
            Err(MeshFileError::Invalid {
                source: DdafsError::InvalidMesh {
                    defect: MeshDefect::NotOnBase,
                    ..
                },
                ..
            })
        ));
        let m = read_mesh(
            &path,
            &MeshReadOptions {
                scale: 0.001,
                place_on_base: true,
            },
        )
        .unwrap();
        assert!((m.volume() - 0.02 * 0.01 * 0.005).abs() < 1e-15);
        // An open mesh: one facet missing.
        let mut open = part.triangles().to_vec();
        open.pop();
        let mut s = String::from("solid open\n");
        for t in &open {
            s += "facet normal 0 0 0\n outer loop\n";
            for &k in t {
                let p = part.vertices()[k as usize];
                s += &format!("  vertex {} {} {}\n", p.x, p.y, p.z);
            }
            s += " endloop\nendfacet\n";
        }
        s += "endsolid open\n";
        let path = dir.join("open.stl");
        std::fs::write(&path, s).unwrap();
        let e = read_mesh(&path, &MeshReadOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("not closed") && e.to_string().contains("open.stl"),
            "{e}"
        );
        // Garbage, truncated binary, an unknown extension, a missing file, a bad scale.
        let path = dir.join("junk.stl");
        std::fs::write(&path, b"\x00\x01garbage").unwrap();
        assert!(matches!(
            read_mesh(&path, &MeshReadOptions::default()),
            Err(MeshFileError::Parse { format: "STL", .. })
        ));
        let mut bin = binary_stl(&part, b"x");
        bin.truncate(bin.len() - 7);
        assert!(mesh_from_stl(&bin, &MeshReadOptions::default()).is_err());
        let path = dir.join("junk.obj");
        std::fs::write(&path, "v 1 2\nf 1 2 3 4\nf 9 9 9\n").unwrap();
        assert!(read_mesh(&path, &MeshReadOptions::default()).is_err());
        std::fs::write(dir.join("x.ply"), "ply").unwrap();
        assert!(matches!(
            read_mesh(&dir.join("x.ply"), &MeshReadOptions::default()),
            Err(MeshFileError::UnknownFormat { .. })
        ));
        assert!(matches!(
            read_mesh(&dir.join("none.stl"), &MeshReadOptions::default()),
            Err(MeshFileError::Io { .. })
        ));
        let good = dir.join("good.obj");
        std::fs::write(&good, obj(&part)).unwrap();
        assert!(read_mesh(
            &good,
            &MeshReadOptions {
                scale: 0.0,
                place_on_base: false
            }
        )
        .is_err());
        assert!(read_mesh(
            &good,
            &MeshReadOptions {
                scale: f64::NAN,
                place_on_base: false
            }
        )
        .is_err());
        assert!(read_mesh(&good, &MeshReadOptions::default()).is_ok());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn random_bytes_never_panic() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let part = Mesh::cuboid(1.0, 1.0, 1.0).unwrap();
        let seeds = [
            binary_stl(&part, b"b"),
            ascii_stl(&part).into_bytes(),
            obj(&part).into_bytes(),
        ];
        for _ in 0..300 {
            let mut b = seeds[rng.random_range(0..3)].clone();
            for _ in 0..rng.random_range(1..8) {
                let i = rng.random_range(0..b.len());
                b[i] = rng.random();
            }
            let _ = mesh_from_stl(&b, &MeshReadOptions::default());
            let _ = mesh_from_obj(&b, &MeshReadOptions::default());
        }
    }
}

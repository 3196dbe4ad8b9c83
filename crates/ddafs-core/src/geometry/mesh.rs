//! Triangle meshes: the object model of the 6-DOF stage (S3), the spatial twin of
//! [`ConvexPolygon`].
//!
//! A [`Mesh`] is a closed, consistently and outward oriented triangle mesh, convex or not, in
//! its own frame, with its resting base on z = 0. It is built on parry3d's [`TriMesh`] (its
//! BVH, and its angle-weighted pseudo-normals for inside/outside), and adds what the
//! measurement models need: the normal cone of every face, edge and vertex, the volume, the
//! bounding radius, the footprint on the support plane and the rotational symmetries.

use std::collections::HashMap;
use std::f64::consts::TAU;
use std::fmt;

use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
use parry3d_f64::shape::{TriMesh, TriMeshFlags, TrianglePointLocation};

use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::pose3::{Point3, Symmetry, UnitQuaternion, Vector3};
use crate::geometry::ConvexPolygon;
use crate::limits::MAX_MESH_TRIANGLES;
use crate::math::{Point2, Real};

/// Which validity check a mesh failed ([`DdafsError::InvalidMesh`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MeshDefect {
    /// Fewer than four triangles (a closed mesh has at least four), or more than
    /// [`MAX_MESH_TRIANGLES`].
    TriangleCount,
    /// A vertex coordinate that is NaN or infinite.
    NonFinite,
    /// A triangle index that names no vertex.
    IndexOutOfRange,
    /// A vertex that no triangle uses.
    UnusedVertex,
    /// A triangle with a repeated vertex or (near) zero area.
    DegenerateTriangle,
    /// Two triangles on the same three vertices.
    DuplicateTriangle,
    /// An edge used by only one triangle: the surface has a hole.
    NotClosed,
    /// An edge traversed twice in the same direction: neighbouring triangles disagree on
    /// which side is out.
    InconsistentOrientation,
    /// An edge shared by more than two triangles, or a vertex where two sheets touch.
    NonManifold,
    /// Consistently oriented, but with the normals pointing inwards (negative volume).
    InsideOut,
    /// The lowest vertex is not on z = 0.
    NotOnBase,
}

impl fmt::Display for MeshDefect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TriangleCount => "triangle count",
            Self::NonFinite => "non-finite coordinate",
            Self::IndexOutOfRange => "index out of range",
            Self::UnusedVertex => "unused vertex",
            Self::DegenerateTriangle => "degenerate triangle",
            Self::DuplicateTriangle => "duplicate triangle",
            Self::NotClosed => "not closed",
            Self::InconsistentOrientation => "inconsistent orientation",
            Self::NonManifold => "non-manifold",
            Self::InsideOut => "inside out",
            Self::NotOnBase => "not on its base",
        })
    }
}

fn bad(defect: MeshDefect, detail: String) -> DdafsError {
    DdafsError::InvalidMesh { defect, detail }
}

/// The feature of a mesh closest to a point: a face, an edge or a vertex.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFeature {
    /// The interior of triangle `0`.
    Face(u32),
    /// The edge between vertices `0` and `1` (ascending).
    Edge(u32, u32),
    /// Vertex `0`.
    Vertex(u32),
}

/// A closed point projection onto a mesh's surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The closest point of the surface, object frame.
    pub point: Point3,
    /// The signed distance: positive outside, negative inside.
    pub signed_distance: Real,
    /// The feature the closest point lies on.
    pub feature: MeshFeature,
}

/// A closed, outward-oriented triangle mesh in its own frame, base on z = 0.
///
/// Triangles are counter-clockwise seen from outside, so that `(b − a) × (c − a)` points
/// out. Validation ([`Mesh::new`]) refuses, with [`DdafsError::InvalidMesh`] naming the
/// [`MeshDefect`]: too few (or too many) triangles, non-finite coordinates, out-of-range
/// indices, unused vertices, degenerate or duplicate triangles, holes, inconsistent or
/// inward orientation, non-manifold edges and vertices, and a lowest vertex off z = 0.
/// Self-intersection is not checked.
#[derive(Clone)]
pub struct Mesh {
    vertices: Vec<Point3>,
    triangles: Vec<[u32; 3]>,
    trimesh: TriMesh,
    face_normals: Vec<Vector3>,
    /// Per triangle, the unit outward normals of its edges `a → b`, `b → c`, `c → a` in its
    /// plane (`(end − start) × n`): the triangle lies on their inner side.
    edge_normals: Vec<[Vector3; 3]>,
    /// Undirected edge (ascending vertices) to its two triangles.
    edge_faces: HashMap<(u32, u32), [u32; 2]>,
    /// For each vertex, its triangles in order around it.
    vertex_rings: Vec<Vec<u32>>,
    volume: Real,
    centroid: Point3,
    bounding_radius: Real,
    footprint: ConvexPolygon,
    symmetry: Symmetry,
    /// The first distance grid built for the mesh ([`Mesh::distance_grid`]), shared by
    /// every belief that asks for the same spacing and margin.
    grid: std::sync::OnceLock<std::sync::Arc<crate::geometry::DistanceGrid>>,
}

impl fmt::Debug for Mesh {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mesh")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .field("volume", &self.volume)
            .field("bounding_radius", &self.bounding_radius)
            .field("symmetry", &self.symmetry)
            .finish()
    }
}

impl PartialEq for Mesh {
    fn eq(&self, other: &Self) -> bool {
        self.vertices == other.vertices && self.triangles == other.triangles
    }
}

/// Largest magnitude of a vertex coordinate, in metres (1000 km): beyond it, volumes and
/// distances would lose all precision or overflow.
pub const MAX_COORDINATE: Real = 1e6;

/// Beyond this distance from the origin, a query point is far outside every mesh:
/// [`Mesh::project`] answers without a query.
pub const FAR_QUERY: Real = 1e12;

/// Largest symmetry order [`Mesh::new`] looks for.
pub const MAX_SYMMETRY_ORDER: u32 = 360;

impl Mesh {
    /// Validates and builds a mesh from vertices and counter-clockwise (seen from outside)
    /// triangles. See the type's documentation for the checks.
    pub fn new(vertices: Vec<Point3>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let m = triangles.len();
        if !(4..=MAX_MESH_TRIANGLES).contains(&m) {
            return Err(bad(
                MeshDefect::TriangleCount,
                format!(
                    "a closed mesh needs at least 4 triangles and at most {MAX_MESH_TRIANGLES}, got {m}"
                ),
            ));
        }
        if vertices.len() > 3 * MAX_MESH_TRIANGLES {
            return Err(bad(
                MeshDefect::UnusedVertex,
                format!(
                    "{} vertices for {m} triangles: some belong to no triangle",
                    vertices.len()
                ),
            ));
        }
        for (i, v) in vertices.iter().enumerate() {
            let ok = |c: Real| c.is_finite() && c.abs() <= MAX_COORDINATE;
            if !(ok(v.x) && ok(v.y) && ok(v.z)) {
                return Err(bad(
                    MeshDefect::NonFinite,
                    format!(
                        "vertex {i} is ({}, {}, {}); coordinates must be finite and within ±{MAX_COORDINATE} m",
                        v.x, v.y, v.z
                    ),
                ));
            }
        }
        let n = vertices.len();
        let mut used = vec![false; n];
        for (t, tri) in triangles.iter().enumerate() {
            for &k in tri {
                if k as usize >= n {
                    return Err(bad(
                        MeshDefect::IndexOutOfRange,
                        format!("triangle {t} names vertex {k}, but there are {n} vertices"),
                    ));
                }
                used[k as usize] = true;
            }
        }
        if let Some(i) = used.iter().position(|u| !u) {
            return Err(bad(
                MeshDefect::UnusedVertex,
                format!("vertex {i} belongs to no triangle"),
            ));
        }
        let scale = vertices
            .iter()
            .map(|v| v.coords.amax())
            .fold(0.0, Real::max)
            .max(Real::MIN_POSITIVE);
        let mut face_normals = Vec::with_capacity(m);
        for (t, &[a, b, c]) in triangles.iter().enumerate() {
            if a == b || b == c || a == c {
                return Err(bad(
                    MeshDefect::DegenerateTriangle,
                    format!("triangle {t} repeats a vertex: [{a}, {b}, {c}]"),
                ));
            }
            let (pa, pb, pc) = (
                vertices[a as usize],
                vertices[b as usize],
                vertices[c as usize],
            );
            let cr = (pb - pa).cross(&(pc - pa));
            let norm = cr.norm();
            if norm <= 1e-12 * scale * scale {
                return Err(bad(
                    MeshDefect::DegenerateTriangle,
                    format!(
                        "triangle {t} [{a}, {b}, {c}] has zero area ({:e})",
                        0.5 * norm
                    ),
                ));
            }
            face_normals.push(cr / norm);
        }
        let mut seen: HashMap<[u32; 3], usize> = HashMap::with_capacity(m);
        for (t, tri) in triangles.iter().enumerate() {
            let mut key = *tri;
            key.sort_unstable();
            if let Some(first) = seen.insert(key, t) {
                return Err(bad(
                    MeshDefect::DuplicateTriangle,
                    format!("triangles {first} and {t} both use vertices {key:?}"),
                ));
            }
        }
        // Edges: each undirected edge in exactly two triangles, once in each direction.
        let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * m);
        let mut undirected: HashMap<(u32, u32), Vec<u32>> = HashMap::with_capacity(3 * m / 2);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (u, v) = (tri[k], tri[(k + 1) % 3]);
                undirected
                    .entry((u.min(v), u.max(v)))
                    .or_default()
                    .push(t as u32);
            }
        }
        for (&(u, v), ts) in &undirected {
            if ts.len() > 2 {
                return Err(bad(
                    MeshDefect::NonManifold,
                    format!("edge ({u}, {v}) is shared by {} triangles {ts:?}", ts.len()),
                ));
            }
        }
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let e = (tri[k], tri[(k + 1) % 3]);
                if let Some(other) = directed.insert(e, t as u32) {
                    return Err(bad(
                        MeshDefect::InconsistentOrientation,
                        format!(
                            "triangles {other} and {t} both run along edge {} → {}",
                            e.0, e.1
                        ),
                    ));
                }
            }
        }
        for (&(u, v), ts) in &undirected {
            if ts.len() < 2 {
                return Err(bad(
                    MeshDefect::NotClosed,
                    format!(
                        "edge ({u}, {v}) belongs to triangle {} only: the surface has a hole",
                        ts[0]
                    ),
                ));
            }
        }
        let edge_faces: HashMap<(u32, u32), [u32; 2]> = undirected
            .into_iter()
            .map(|(e, ts)| (e, [ts[0], ts[1]]))
            .collect();
        // Vertex rings: walk around each vertex across its edges.
        let mut incident = vec![0usize; n];
        for tri in &triangles {
            for &k in tri {
                incident[k as usize] += 1;
            }
        }
        let mut first_tri = vec![u32::MAX; n];
        for (t, tri) in triangles.iter().enumerate() {
            for &k in tri {
                if first_tri[k as usize] == u32::MAX {
                    first_tri[k as usize] = t as u32;
                }
            }
        }
        let mut vertex_rings = Vec::with_capacity(n);
        for v in 0..n as u32 {
            let start = first_tri[v as usize];
            let mut ring = Vec::with_capacity(incident[v as usize]);
            let mut t = start;
            loop {
                ring.push(t);
                let tri = triangles[t as usize];
                let i = tri.iter().position(|&k| k == v).unwrap_or(0);
                let next = tri[(i + 1) % 3];
                // The triangle across edge v → next runs next → v.
                match directed.get(&(next, v)) {
                    Some(&u) if u != start && ring.len() <= incident[v as usize] => t = u,
                    _ => break,
                }
            }
            if ring.len() != incident[v as usize] {
                return Err(bad(
                    MeshDefect::NonManifold,
                    format!(
                        "vertex {v}: its {} triangles form more than one fan (a pinch point)",
                        incident[v as usize]
                    ),
                ));
            }
            vertex_rings.push(ring);
        }
        // Volume and centroid by the divergence theorem.
        let mut six_v = 0.0;
        let mut moment = Vector3::zeros();
        for &[a, b, c] in &triangles {
            let (pa, pb, pc) = (
                vertices[a as usize].coords,
                vertices[b as usize].coords,
                vertices[c as usize].coords,
            );
            let d = pa.dot(&pb.cross(&pc));
            six_v += d;
            moment += d * (pa + pb + pc);
        }
        let volume = six_v / 6.0;
        if volume <= 1e-12 * scale * scale * scale {
            return Err(bad(
                MeshDefect::InsideOut,
                format!(
                    "the signed volume is {volume:e}: the triangles are wound clockwise seen from outside (reverse each one)"
                ),
            ));
        }
        let centroid = Point3::from(moment / (4.0 * six_v));
        let z_min = vertices.iter().map(|v| v.z).fold(Real::INFINITY, Real::min);
        if z_min.abs() > 1e-9 * scale {
            return Err(bad(
                MeshDefect::NotOnBase,
                format!("the lowest vertex is at z = {z_min}, expected 0 (the resting base)"),
            ));
        }
        let bounding_radius = vertices
            .iter()
            .map(|v| v.coords.norm())
            .fold(0.0, Real::max);
        let footprint = ConvexPolygon::new(convex_hull_xy(&vertices))?;
        let trimesh =
            TriMesh::with_flags(vertices.clone(), triangles.clone(), TriMeshFlags::ORIENTED)
                .map_err(|e| {
                    bad(
                        MeshDefect::TriangleCount,
                        format!("parry refused the mesh: {e:?}"),
                    )
                })?;
        let edge_normals = triangles
            .iter()
            .zip(&face_normals)
            .map(|(&[a, b, c], n)| {
                let (pa, pb, pc) = (
                    vertices[a as usize],
                    vertices[b as usize],
                    vertices[c as usize],
                );
                [(pa, pb), (pb, pc), (pc, pa)].map(|(u, v)| {
                    let m = (v - u).cross(n);
                    let l = m.norm();
                    if l > 0.0 {
                        m / l
                    } else {
                        Vector3::zeros()
                    }
                })
            })
            .collect();
        let mut mesh = Self {
            vertices,
            triangles,
            trimesh,
            edge_normals,
            face_normals,
            edge_faces,
            vertex_rings,
            volume,
            centroid,
            bounding_radius,
            footprint,
            symmetry: Symmetry::none(),
            grid: std::sync::OnceLock::new(),
        };
        mesh.symmetry = mesh.detect_symmetry();
        Ok(mesh)
    }

    /// A box `lx × ly × lz`, centred on the origin in x and y, base on z = 0 (12 triangles).
    pub fn cuboid(lx: Real, ly: Real, lz: Real) -> Result<Self> {
        let rect = ConvexPolygon::rectangle(lx, ly)?;
        Self::extrude(&rect, lz)
    }

    /// The prism of a convex polygon (object frame, in the plane) from z = 0 to `height`.
    pub fn extrude(polygon: &ConvexPolygon, height: Real) -> Result<Self> {
        let outline = polygon.vertices().to_vec();
        let k = outline.len() as u32;
        let fan: Vec<[u32; 3]> = (1..k - 1).map(|i| [0, i, i + 1]).collect();
        prism(&outline, &fan, height)
    }

    /// The prism of a simple polygon (convex or not, either winding) from z = 0 to `height`.
    /// The outline is triangulated by ear clipping.
    pub fn prism(outline: &[Point2], height: Real) -> Result<Self> {
        let ccw = simple_ccw(outline)?;
        let tris = ear_clip(&ccw)?;
        prism(&ccw, &tris, height)
    }

    /// An L-bracket, a non-convex test part without rotational symmetry: a foot of
    /// `length` along x and a wall of `height`, both `thickness` thick, `width` deep along y.
    /// The foot's bottom is the base (z = 0), centred on the origin; the wall stands at −x.
    pub fn l_bracket(length: Real, width: Real, height: Real, thickness: Real) -> Result<Self> {
        let (a, h, t) = (
            check_positive("length", length)?,
            check_positive("height", height)?,
            check_positive("thickness", thickness)?,
        );
        check_positive("width", width)?;
        if t >= a || t >= h {
            return Err(DdafsError::InvalidArgument {
                name: "thickness",
                reason: format!("{t} must be less than the length {a} and the height {h}"),
            });
        }
        let x0 = -0.5 * a;
        let profile = [
            Point2::new(x0, 0.0),
            Point2::new(-x0, 0.0),
            Point2::new(-x0, t),
            Point2::new(x0 + t, t),
            Point2::new(x0 + t, h),
            Point2::new(x0, h),
        ];
        profile_extrusion(&profile, width)
    }

    /// A V-block with its groove off-centre, a non-convex test part without rotational
    /// symmetry: a block `length × width × height` (base on z = 0, centred on the origin),
    /// with a V groove along y, `groove_width` wide at the top, `groove_depth` deep, its
    /// axis at `x = groove_offset`.
    pub fn v_block(
        length: Real,
        width: Real,
        height: Real,
        groove_width: Real,
        groove_depth: Real,
        groove_offset: Real,
    ) -> Result<Self> {
        let (a, h) = (
            check_positive("length", length)?,
            check_positive("height", height)?,
        );
        check_positive("width", width)?;
        let gw = check_positive("groove_width", groove_width)?;
        let gd = check_positive("groove_depth", groove_depth)?;
        let c = crate::error::check_finite("groove_offset", groove_offset)?;
        if gd >= h {
            return Err(DdafsError::InvalidArgument {
                name: "groove_depth",
                reason: format!("{gd} must be less than the height {h}"),
            });
        }
        if c - 0.5 * gw <= -0.5 * a || c + 0.5 * gw >= 0.5 * a {
            return Err(DdafsError::InvalidArgument {
                name: "groove_offset",
                reason: format!(
                    "the groove [{}, {}] must lie inside the block's top [{}, {}]",
                    c - 0.5 * gw,
                    c + 0.5 * gw,
                    -0.5 * a,
                    0.5 * a
                ),
            });
        }
        let profile = [
            Point2::new(-0.5 * a, 0.0),
            Point2::new(0.5 * a, 0.0),
            Point2::new(0.5 * a, h),
            Point2::new(c + 0.5 * gw, h),
            Point2::new(c, h - gd),
            Point2::new(c - 0.5 * gw, h),
            Point2::new(-0.5 * a, h),
        ];
        profile_extrusion(&profile, width)
    }

    /// The vertices, object frame.
    pub fn vertices(&self) -> &[Point3] {
        &self.vertices
    }

    /// The triangles, counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The enclosed volume, in m³.
    pub fn volume(&self) -> Real {
        self.volume
    }

    /// The centroid of the enclosed volume, object frame.
    pub fn centroid(&self) -> Point3 {
        self.centroid
    }

    /// The height of the mesh's highest vertex over its base (z = 0), metres.
    pub fn height(&self) -> Real {
        self.trimesh.local_aabb().maxs.z
    }

    /// The largest distance of a vertex from the frame's origin, in metres: the radius of
    /// the smallest origin-centred ball that holds the mesh.
    pub fn bounding_radius(&self) -> Real {
        self.bounding_radius
    }

    /// The convex hull of the mesh's projection on z = 0, the object model S1 and S2 use
    /// for a mesh (its bounding circle for S1, the polygon for S2).
    pub fn footprint(&self) -> &ConvexPolygon {
        &self.footprint
    }

    /// The detected rotational symmetries: the rotations about the origin–centroid line by
    /// `2π k / n` (`n ≤` [`MAX_SYMMETRY_ORDER`]) that map every vertex onto a vertex and every
    /// triangle's centroid onto the surface.
    pub fn symmetry(&self) -> Symmetry {
        self.symmetry
    }

    /// The unit outward normal of triangle `t` (`None` if out of range).
    pub fn face_normal(&self, t: u32) -> Option<Vector3> {
        self.face_normals.get(t as usize).copied()
    }

    /// The unit outward normals, in its plane, of triangle `t`'s edges `a → b`, `b → c`,
    /// `c → a` (zero for a degenerate edge), if `t` is in range: separating axes for cheap
    /// lower bounds of distances to the triangle.
    pub(crate) fn edge_normals(&self, t: u32) -> Option<&[Vector3; 3]> {
        self.edge_normals.get(t as usize)
    }

    /// The parry3d mesh (with pseudo-normals), for parry's queries.
    pub fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }

    /// The closest surface point to `p` (object frame), its signed distance (negative
    /// inside, by parry's angle-weighted pseudo-normals) and the feature it lies on.
    ///
    /// A point that is not finite, or farther than [`FAR_QUERY`] from the origin, gets an
    /// infinite distance (outside) at vertex 0, without a query.
    pub fn project(&self, p: &Point3) -> SurfacePoint {
        let far = SurfacePoint {
            point: self.vertices[0],
            signed_distance: Real::INFINITY,
            feature: MeshFeature::Vertex(0),
        };
        if is_far(p) {
            return far;
        }
        let Some((proj, (t, loc))) = self.project_with_location(p) else {
            return far;
        };
        let tri = self.triangles.get(t as usize).copied().unwrap_or([0, 0, 0]);
        let feature = match loc {
            TrianglePointLocation::OnVertex(i) => MeshFeature::Vertex(tri[i as usize % 3]),
            TrianglePointLocation::OnEdge(i, _) => {
                let (u, v) = match i {
                    0 => (tri[0], tri[1]),
                    1 => (tri[1], tri[2]),
                    _ => (tri[0], tri[2]),
                };
                MeshFeature::Edge(u.min(v), u.max(v))
            }
            TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => {
                MeshFeature::Face(t)
            }
        };
        let d = (p - proj.point).norm();
        SurfacePoint {
            point: proj.point,
            signed_distance: if proj.is_inside { -d } else { d },
            feature,
        }
    }

    /// parry3d's `project_local_point_and_get_location_with_max_dist(p, false, ∞)` on the
    /// mesh, bit for bit: the same best-first BVH search (`Bvh::find_best`, the same node
    /// and leaf costs) and the same inside test by pseudo-normals, but a triangle is
    /// skipped before its projection when a lower bound of its distance (the plane's
    /// distance and the in-plane distance to its edges' lines, `√(h² + e²)`) exceeds the
    /// best distance so far by more than a slack far above the rounding: its projection
    /// could not have been the new best.
    fn project_with_location(
        &self,
        p: &Point3,
    ) -> Option<(
        parry3d_f64::query::PointProjection,
        (u32, TrianglePointLocation),
    )> {
        use parry3d_f64::partitioning::BvhNode;
        let tm = &self.trimesh;
        let slack = 1e-9 * (p.coords.amax() + self.bounding_radius);
        let (t, (_, (mut proj, loc))) = tm.bvh().find_best(
            Real::MAX,
            |node: &BvhNode, _| node.aabb().distance_to_local_point(p, true),
            |t, best| {
                if let (Some(&[i, _, _]), Some(n), Some(ms), Some(tri)) = (
                    self.triangles.get(t as usize),
                    self.face_normals.get(t as usize),
                    self.edge_normals.get(t as usize),
                    self.triangles.get(t as usize),
                ) {
                    let h = n.dot(&(p - self.vertices[i as usize]));
                    let mut e: Real = 0.0;
                    for (m, &v) in ms.iter().zip(tri) {
                        e = e.max(m.dot(&(p - self.vertices[v as usize])));
                    }
                    let gap = best + slack;
                    if h * h + e * e > gap * gap {
                        return None;
                    }
                }
                let proj = tm
                    .triangle(t)
                    .project_local_point_and_get_location(p, false);
                Some((nalgebra::distance(&proj.0.point, p), proj))
            },
        )?;
        if let Some(pn) = tm.pseudo_normals_if_oriented() {
            let pseudo_normal = match loc {
                TrianglePointLocation::OnFace(..) | TrianglePointLocation::OnSolid => {
                    Some(tm.triangle(t).scaled_normal())
                }
                TrianglePointLocation::OnEdge(i, _) => pn
                    .edges_pseudo_normal
                    .get(t as usize)
                    .map(|e| e[i as usize]),
                TrianglePointLocation::OnVertex(i) => tm
                    .indices()
                    .get(t as usize)
                    .and_then(|idx| pn.vertices_pseudo_normal.get(idx[i as usize] as usize))
                    .copied(),
            };
            if let Some(pseudo_normal) = pseudo_normal {
                let dpt = p - proj.point;
                proj.is_inside = dpt.dot(&pseudo_normal) <= 0.0;
            }
        }
        Some((proj, (t, loc)))
    }

    /// Signed distance of `p` (object frame) to the surface: positive outside.
    pub fn signed_distance(&self, p: &Point3) -> Real {
        self.project(p).signed_distance
    }

    /// Whether `p` (object frame) is inside the closed mesh (or on its surface).
    pub fn contains(&self, p: &Point3) -> bool {
        !is_far(p) && self.project(p).signed_distance <= 0.0
    }

    /// The mesh's [`DistanceGrid`](crate::geometry::DistanceGrid) with node `spacing` over
    /// its box grown by `margin`: the first one built is kept and shared by later calls
    /// with the same two values (a campaign builds it once per mesh); other values build a
    /// new one. Errors as [`DistanceGrid::new`](crate::geometry::DistanceGrid::new).
    pub fn distance_grid(
        &self,
        spacing: Real,
        margin: Real,
    ) -> Result<std::sync::Arc<crate::geometry::DistanceGrid>> {
        use crate::geometry::DistanceGrid;
        let matches = |g: &DistanceGrid| g.spacing() == spacing && g.margin() == margin;
        if let Some(g) = self.grid.get() {
            if matches(g) {
                return Ok(g.clone());
            }
            return Ok(std::sync::Arc::new(DistanceGrid::new(
                self, spacing, margin,
            )?));
        }
        let g = std::sync::Arc::new(DistanceGrid::new(self, spacing, margin)?);
        Ok(self.grid.get_or_init(|| g.clone()).clone())
    }

    /// The outward normals of the faces around `feature`: one for a face, the two of an
    /// edge's triangles, and the ring of a vertex's triangles in order around it.
    pub fn feature_normals(&self, feature: MeshFeature) -> Vec<Vector3> {
        match feature {
            MeshFeature::Face(t) => self.face_normal(t).into_iter().collect(),
            MeshFeature::Edge(u, v) => self
                .edge_faces
                .get(&(u.min(v), u.max(v)))
                .map(|ts| ts.iter().map(|&t| self.face_normals[t as usize]).collect())
                .unwrap_or_default(),
            MeshFeature::Vertex(v) => self
                .vertex_rings
                .get(v as usize)
                .map(|r| r.iter().map(|&t| self.face_normals[t as usize]).collect())
                .unwrap_or_default(),
        }
    }

    /// The angle, in `[0, π]`, from the unit vector `n` to the normal cone of `feature`: the
    /// set of outward normals a sphere touching that feature can see (the face's normal;
    /// the arc between an edge's two face normals; the spherical polygon of a convex vertex's
    /// face normals). Zero when `n` is in the cone. The spatial twin of S2's vertex-aware
    /// normals (Eq. 15's Δ_fn).
    pub fn normal_cone_angle(&self, feature: MeshFeature, n: &Vector3) -> Real {
        // The feature's normals as `feature_normals` lists them, without allocating for a
        // face, an edge or a vertex of at most `RING` triangles.
        const RING: usize = 16;
        let normal = |t: u32| self.face_normals.get(t as usize).copied();
        match feature {
            MeshFeature::Face(t) => match normal(t) {
                Some(m) => cone_angle(&[m], n),
                None => cone_angle(&[], n),
            },
            MeshFeature::Edge(u, v) => match self.edge_faces.get(&(u.min(v), u.max(v))) {
                Some(&[a, b]) => cone_angle(
                    &[self.face_normals[a as usize], self.face_normals[b as usize]],
                    n,
                ),
                None => cone_angle(&[], n),
            },
            MeshFeature::Vertex(v) => match self.vertex_rings.get(v as usize) {
                Some(ring) if ring.len() <= RING => {
                    let mut ms = [Vector3::zeros(); RING];
                    for (m, &t) in ms.iter_mut().zip(ring) {
                        *m = self.face_normals[t as usize];
                    }
                    cone_angle(&ms[..ring.len()], n)
                }
                _ => cone_angle(&self.feature_normals(feature), n),
            },
        }
    }

    fn detect_symmetry(&self) -> Symmetry {
        let axis = self.centroid.coords;
        let Ok(sym_axis) = Symmetry::cyclic(axis, 1) else {
            return Symmetry::none();
        };
        let axis = sym_axis.axis();
        let tol = 1e-6 * self.bounding_radius.max(Real::MIN_POSITIVE);
        // Vertices sorted by height along the axis: a rotation keeps it.
        let mut order: Vec<(Real, u32)> = self
            .vertices
            .iter()
            .enumerate()
            .map(|(i, v)| (v.coords.dot(&axis), i as u32))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let maps_vertices = |q: &UnitQuaternion| {
            self.vertices.iter().all(|v| {
                let w = q * v;
                let h = w.coords.dot(&axis);
                let lo = order.partition_point(|e| e.0 < h - tol);
                order[lo..]
                    .iter()
                    .take_while(|e| e.0 <= h + tol)
                    .any(|e| (self.vertices[e.1 as usize] - w).norm() <= tol)
            })
        };
        let maps_surface = |q: &UnitQuaternion| {
            self.triangles.iter().all(|&[a, b, c]| {
                let g = Point3::from(
                    (self.vertices[a as usize].coords
                        + self.vertices[b as usize].coords
                        + self.vertices[c as usize].coords)
                        / 3.0,
                );
                self.trimesh.distance_to_local_point(&(q * g), false) <= tol
            })
        };
        let unit = nalgebra::Unit::new_unchecked(axis);
        for k in (2..=MAX_SYMMETRY_ORDER).rev() {
            let q = UnitQuaternion::from_axis_angle(&unit, TAU / k as Real);
            if maps_vertices(&q) && maps_surface(&q) {
                return Symmetry::cyclic(axis, k).unwrap_or_else(|_| Symmetry::none());
            }
        }
        sym_axis
    }
}

/// Whether `p` is non-finite or beyond [`FAR_QUERY`] on some axis (NaN counts as far).
fn is_far(p: &Point3) -> bool {
    !(p.x.abs() <= FAR_QUERY && p.y.abs() <= FAR_QUERY && p.z.abs() <= FAR_QUERY)
}

/// The angle from unit `n` to the cone spanned by the unit normals `ms` (see
/// [`Mesh::normal_cone_angle`]).
pub fn cone_angle(ms: &[Vector3], n: &Vector3) -> Real {
    match ms.len() {
        0 => std::f64::consts::PI,
        1 => angle_between(n, &ms[0]),
        2 => arc_angle(n, &ms[0], &ms[1]),
        k => {
            // Inside a convex spherical polygon: n on the same side of every non-degenerate
            // edge as the (normalised) mean normal.
            let mean: Vector3 = ms.iter().sum();
            let mut inside = mean.norm() > 1e-12;
            if inside {
                for i in 0..k {
                    let c = ms[i].cross(&ms[(i + 1) % k]);
                    if c.norm() <= 1e-12 {
                        continue;
                    }
                    let sm = c.dot(&mean);
                    let sn = c.dot(n);
                    if sm.abs() <= 1e-12 || sm * sn < 0.0 {
                        inside = false;
                        break;
                    }
                }
            }
            if inside {
                return 0.0;
            }
            (0..k)
                .map(|i| arc_angle(n, &ms[i], &ms[(i + 1) % k]))
                .fold(std::f64::consts::PI, Real::min)
        }
    }
}

/// The angle between two vectors, in `[0, π]`, accurate near 0 and π.
pub fn angle_between(a: &Vector3, b: &Vector3) -> Real {
    a.cross(b).norm().atan2(a.dot(b))
}

/// The angle from unit `n` to the shorter great-circle arc between unit `a` and `b`.
fn arc_angle(n: &Vector3, a: &Vector3, b: &Vector3) -> Real {
    let c = a.cross(b);
    let cn = c.norm();
    let ends = angle_between(n, a).min(angle_between(n, b));
    if cn <= 1e-12 {
        return ends;
    }
    let c = c / cn;
    let q = n - c * n.dot(&c);
    let qn = q.norm();
    if qn <= 1e-15 {
        return ends;
    }
    let q = q / qn;
    if a.cross(&q).dot(&c) >= 0.0 && q.cross(b).dot(&c) >= 0.0 {
        n.dot(&c).abs().atan2(n.dot(&q)).min(ends)
    } else {
        ends
    }
}

/// Convex hull (Andrew's monotone chain) of the vertices' (x, y), counter-clockwise.
fn convex_hull_xy(vertices: &[Point3]) -> Vec<Point2> {
    let mut pts: Vec<Point2> = vertices.iter().map(|v| Point2::new(v.x, v.y)).collect();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let turn =
        |o: &Point2, a: &Point2, b: &Point2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let chain = |it: &mut dyn Iterator<Item = &Point2>| {
        let mut h: Vec<Point2> = Vec::new();
        for p in it {
            while h.len() >= 2 && turn(&h[h.len() - 2], &h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(*p);
        }
        h.pop();
        h
    };
    let mut hull = chain(&mut pts.iter());
    hull.extend(chain(&mut pts.iter().rev()));
    hull
}

/// The outline counter-clockwise, checked to be a simple polygon.
fn simple_ccw(outline: &[Point2]) -> Result<Vec<Point2>> {
    let n = outline.len();
    let fail = |reason: String| DdafsError::DegeneratePolygon { reason };
    if n < 3 {
        return Err(fail(format!("needs at least 3 vertices, got {n}")));
    }
    for (i, v) in outline.iter().enumerate() {
        if !v.x.is_finite() || !v.y.is_finite() {
            return Err(fail(format!(
                "vertex {i} is not finite: ({}, {})",
                v.x, v.y
            )));
        }
    }
    let area2: Real = (0..n)
        .map(|i| {
            let (a, b) = (outline[i], outline[(i + 1) % n]);
            a.x * b.y - a.y * b.x
        })
        .sum();
    let scale = outline.iter().map(|v| v.coords.amax()).fold(0.0, Real::max);
    if area2.abs() <= 1e-14 * scale * scale {
        return Err(fail("zero area".into()));
    }
    let mut v = outline.to_vec();
    if area2 < 0.0 {
        v.reverse();
    }
    // No two non-adjacent edges may meet.
    for i in 0..n {
        for j in i + 1..n {
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue;
            }
            if segments_touch(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]) {
                return Err(fail(format!("edges {i} and {j} intersect")));
            }
        }
    }
    Ok(v)
}

fn segments_touch(a: Point2, b: Point2, c: Point2, d: Point2) -> bool {
    let o = |p: Point2, q: Point2, r: Point2| (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x);
    let (d1, d2, d3, d4) = (o(c, d, a), o(c, d, b), o(a, b, c), o(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: Point2, q: Point2, r: Point2| {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

/// Ear clipping of a simple counter-clockwise polygon: counter-clockwise triangles.
fn ear_clip(v: &[Point2]) -> Result<Vec<[u32; 3]>> {
    let cross =
        |o: Point2, a: Point2, b: Point2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut idx: Vec<u32> = (0..v.len() as u32).collect();
    let mut out = Vec::with_capacity(v.len().saturating_sub(2));
    let mut guard = 0usize;
    while idx.len() > 3 {
        let k = idx.len();
        let mut clipped = false;
        for i in 0..k {
            let (ia, ib, ic) = (idx[(i + k - 1) % k], idx[i], idx[(i + 1) % k]);
            let (a, b, c) = (v[ia as usize], v[ib as usize], v[ic as usize]);
            if cross(a, b, c) <= 0.0 {
                continue;
            }
            let blocked = idx.iter().any(|&j| {
                if j == ia || j == ib || j == ic {
                    return false;
                }
                let p = v[j as usize];
                cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
            });
            if !blocked {
                out.push([ia, ib, ic]);
                idx.remove(i);
                clipped = true;
                break;
            }
        }
        guard += 1;
        if !clipped || guard > v.len() {
            return Err(DdafsError::DegeneratePolygon {
                reason: "the outline could not be triangulated (collinear or touching edges)"
                    .into(),
            });
        }
    }
    out.push([idx[0], idx[1], idx[2]]);
    Ok(out)
}

/// The prism of a counter-clockwise outline with a counter-clockwise triangulation.
fn prism(outline: &[Point2], tris: &[[u32; 3]], height: Real) -> Result<Mesh> {
    let h = check_positive("height", height)?;
    let (vs, ts) = prism_buffers(outline, tris, h);
    Mesh::new(vs, ts)
}

fn prism_buffers(outline: &[Point2], tris: &[[u32; 3]], h: Real) -> (Vec<Point3>, Vec<[u32; 3]>) {
    let k = outline.len() as u32;
    let mut vs: Vec<Point3> = outline.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
    vs.extend(outline.iter().map(|p| Point3::new(p.x, p.y, h)));
    let mut ts = Vec::with_capacity(2 * tris.len() + 2 * k as usize);
    for &[a, b, c] in tris {
        ts.push([a, c, b]);
        ts.push([k + a, k + b, k + c]);
    }
    for i in 0..k {
        let j = (i + 1) % k;
        ts.push([i, j, k + j]);
        ts.push([i, k + j, k + i]);
    }
    (vs, ts)
}

/// A profile in the (x, z) plane (z ≥ 0), extruded `width` along y and centred on y = 0.
fn profile_extrusion(profile: &[Point2], width: Real) -> Result<Mesh> {
    let w = check_positive("width", width)?;
    let ccw = simple_ccw(profile)?;
    let tris = ear_clip(&ccw)?;
    let (vs, ts) = prism_buffers(&ccw, &tris, w);
    // (u, v, s) → (u, w/2 − s, v): a proper rotation (det +1) and a shift, so the winding
    // stays outward.
    let vs = vs
        .into_iter()
        .map(|p| Point3::new(p.x, 0.5 * w - p.z, p.y))
        .collect();
    Mesh::new(vs, ts)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn defect(r: Result<Mesh>) -> MeshDefect {
        match r {
            Err(DdafsError::InvalidMesh { defect, .. }) => defect,
            other => panic!("expected an invalid mesh, got {other:?}"),
        }
    }

    fn tetra() -> (Vec<Point3>, Vec<[u32; 3]>) {
        (
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(0.0, 0.0, 1.0),
            ],
            vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
        )
    }

    #[test]
    fn box_quantities() {
        let m = Mesh::cuboid(0.2, 0.1, 0.05).unwrap();
        assert_eq!(m.triangles().len(), 12);
        assert!((m.volume() - 0.2 * 0.1 * 0.05).abs() < 1e-15);
        let r = (0.1f64.powi(2) + 0.05f64.powi(2) + 0.05f64.powi(2)).sqrt();
        assert!((m.bounding_radius() - r).abs() < 1e-15);
        assert!((m.footprint().area() - 0.02).abs() < 1e-15);
        assert!((m.centroid() - Point3::new(0.0, 0.0, 0.025)).norm() < 1e-15);
        assert_eq!(m.symmetry().order(), 2);
        let sq = Mesh::cuboid(0.1, 0.1, 0.3).unwrap();
        assert_eq!(sq.symmetry().order(), 4);
        assert!((sq.symmetry().axis() - Vector3::z()).norm() < 1e-12);
        let t = tetra();
        let tm = Mesh::new(t.0, t.1).unwrap();
        assert!((tm.volume() - 1.0 / 6.0).abs() < 1e-15);
        assert_eq!(
            tm.symmetry().order(),
            3,
            "the regular corner tetrahedron is C3 about (1,1,1)"
        );
    }

    #[test]
    fn extrusions_and_test_parts() {
        let hex = ConvexPolygon::new(
            (0..6)
                .map(|i| {
                    let a = TAU * i as Real / 6.0;
                    Point2::new(0.05 * a.cos(), 0.05 * a.sin())
                })
                .collect(),
        )
        .unwrap();
        let m = Mesh::extrude(&hex, 0.02).unwrap();
        assert!((m.volume() - hex.area() * 0.02).abs() < 1e-15);
        assert_eq!(m.symmetry().order(), 6);
        let l = Mesh::l_bracket(0.12, 0.06, 0.08, 0.01).unwrap();
        let vol = (0.12 * 0.01 + 0.01 * 0.07) * 0.06;
        assert!((l.volume() - vol).abs() < 1e-15, "{}", l.volume());
        assert_eq!(l.symmetry().order(), 1);
        assert!((l.footprint().area() - 0.12 * 0.06).abs() < 1e-15);
        let v = Mesh::v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.015).unwrap();
        let vol = (0.1 * 0.04 - 0.5 * 0.03 * 0.015) * 0.05;
        assert!((v.volume() - vol).abs() < 1e-15);
        assert_eq!(v.symmetry().order(), 1);
        // Centred, the V-block has a C2 about the vertical through its centroid.
        let vc = Mesh::v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.0).unwrap();
        assert_eq!(vc.symmetry().order(), 2);
        // A non-convex prism by ear clipping: a U.
        let u = [
            (0.0, 0.0),
            (0.3, 0.0),
            (0.3, 0.2),
            (0.2, 0.2),
            (0.2, 0.1),
            (0.1, 0.1),
            (0.1, 0.2),
            (0.0, 0.2),
        ]
        .map(|(x, y)| Point2::new(x - 0.15, y - 0.1));
        let um = Mesh::prism(&u, 0.01).unwrap();
        assert!((um.volume() - 0.05 * 0.01).abs() < 1e-15);
        assert!(Mesh::prism(&u[..2], 0.01).is_err());
        assert!(Mesh::l_bracket(0.1, 0.1, 0.1, 0.2).is_err());
        assert!(Mesh::v_block(0.1, 0.05, 0.04, 0.03, 0.015, 0.04).is_err());
        assert!(Mesh::cuboid(0.1, -1.0, 0.1).is_err());
    }

    #[test]
    fn validation_names_the_defect() {
        let (v, t) = tetra();
        assert_eq!(
            defect(Mesh::new(v.clone(), t[..3].to_vec())),
            MeshDefect::TriangleCount
        );
        let mut nan = v.clone();
        nan[2].y = f64::NAN;
        assert_eq!(defect(Mesh::new(nan, t.clone())), MeshDefect::NonFinite);
        let mut oob = t.clone();
        oob[1][2] = 9;
        assert_eq!(
            defect(Mesh::new(v.clone(), oob)),
            MeshDefect::IndexOutOfRange
        );
        let mut extra = v.clone();
        extra.push(Point3::new(5.0, 5.0, 5.0));
        assert_eq!(
            defect(Mesh::new(extra, t.clone())),
            MeshDefect::UnusedVertex
        );
        let mut rep = t.clone();
        rep[0] = [0, 0, 1];
        assert_eq!(
            defect(Mesh::new(v.clone(), rep)),
            MeshDefect::DegenerateTriangle
        );
        let mut flat = v.clone();
        flat[3] = Point3::new(0.5, 0.5, 0.0);
        assert_eq!(
            defect(Mesh::new(flat, t.clone())),
            MeshDefect::DegenerateTriangle
        );
        let mut dup = t.clone();
        dup.push([2, 1, 0]);
        assert_eq!(
            defect(Mesh::new(v.clone(), dup)),
            MeshDefect::DuplicateTriangle
        );
        let mut flip = t.clone();
        flip[2] = [1, 3, 2];
        assert_eq!(
            defect(Mesh::new(v.clone(), flip)),
            MeshDefect::InconsistentOrientation
        );
        let inward: Vec<[u32; 3]> = t.iter().map(|&[a, b, c]| [a, c, b]).collect();
        assert_eq!(defect(Mesh::new(v.clone(), inward)), MeshDefect::InsideOut);
        let lifted: Vec<Point3> = v.iter().map(|p| p + Vector3::new(0.0, 0.0, 0.1)).collect();
        assert_eq!(defect(Mesh::new(lifted, t.clone())), MeshDefect::NotOnBase);
        // A hole: the box without one of its top triangles... plus a cap to keep 12.
        let b = Mesh::cuboid(1.0, 1.0, 1.0).unwrap();
        let mut open = b.triangles().to_vec();
        open.remove(1);
        assert_eq!(
            defect(Mesh::new(b.vertices().to_vec(), open)),
            MeshDefect::NotClosed
        );
        // Two tetrahedra sharing one vertex, (1, 0, 0): a pinch point.
        let mut pv = v.clone();
        pv.extend(v[1..].iter().map(|p| p + Vector3::new(1.0, 0.0, 0.0)));
        let remap = [1u32, 4, 5, 6];
        let mut pt = t.clone();
        pt.extend(t.iter().map(|tri| tri.map(|k| remap[k as usize])));
        assert_eq!(defect(Mesh::new(pv, pt)), MeshDefect::NonManifold);
        // Four triangles on one edge.
        let mut fv = b.vertices().to_vec();
        let n0 = fv.len() as u32;
        fv.push(Point3::new(0.0, 0.0, 3.0));
        fv.push(Point3::new(0.1, 0.0, 3.0));
        let mut ft = b.triangles().to_vec();
        let [a, c, _] = ft[1];
        ft.push([a, c, n0]);
        ft.push([c, a, n0 + 1]);
        assert_eq!(defect(Mesh::new(fv, ft)), MeshDefect::NonManifold);
        let mut huge = v.clone();
        huge[3].z = 1e300;
        assert_eq!(defect(Mesh::new(huge, t.clone())), MeshDefect::NonFinite);
        let tm = Mesh::new(v.clone(), t.clone()).unwrap();
        for p in [
            Point3::new(f64::NAN, 0.0, 0.0),
            Point3::new(1e300, -1e300, 1e300),
            Point3::new(f64::INFINITY, 0.0, 0.0),
        ] {
            assert_eq!(tm.signed_distance(&p), f64::INFINITY);
            assert!(!tm.contains(&p));
        }
        let msg = Mesh::new(v, t[..3].to_vec()).unwrap_err().to_string();
        assert!(
            msg.contains("triangle count") && msg.contains("got 3"),
            "{msg}"
        );
    }

    /// Inside test by ray parity against every triangle (brute force; also the reference of
    /// the S3 models' tests).
    pub(crate) fn inside_brute(m: &Mesh, p: &Point3) -> bool {
        let dir = Vector3::new(0.5377, 0.8313, 0.1411).normalize();
        let mut hits = 0;
        for &[a, b, c] in m.triangles() {
            let (a, b, c) = (
                m.vertices()[a as usize],
                m.vertices()[b as usize],
                m.vertices()[c as usize],
            );
            let e1 = b - a;
            let e2 = c - a;
            let h = dir.cross(&e2);
            let det = e1.dot(&h);
            if det.abs() < 1e-15 {
                continue;
            }
            let s = p - a;
            let u = s.dot(&h) / det;
            let q = s.cross(&e1);
            let v = dir.dot(&q) / det;
            let t = e2.dot(&q) / det;
            if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0 {
                hits += 1;
            }
        }
        hits % 2 == 1
    }

    /// Dense samples of the surface: a barycentric grid of `k` steps on every triangle.
    pub(crate) fn surface_samples(m: &Mesh, k: usize) -> Vec<Point3> {
        let mut out = Vec::new();
        for &[a, b, c] in m.triangles() {
            let (a, b, c) = (
                m.vertices()[a as usize],
                m.vertices()[b as usize],
                m.vertices()[c as usize],
            );
            for i in 0..=k {
                for j in 0..=k - i {
                    let (u, v) = (i as Real / k as Real, j as Real / k as Real);
                    out.push(a + (b - a) * u + (c - a) * v);
                }
            }
        }
        out
    }

    #[test]
    fn signed_distance_against_brute_force() {
        for m in [
            Mesh::cuboid(0.2, 0.1, 0.05).unwrap(),
            Mesh::l_bracket(0.12, 0.06, 0.08, 0.015).unwrap(),
        ] {
            let samples = surface_samples(&m, 40);
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let r = m.bounding_radius();
            for _ in 0..200 {
                let p = Point3::new(
                    rng.random_range(-r..r),
                    rng.random_range(-r..r),
                    rng.random_range(-0.2 * r..r),
                );
                let sp = m.project(&p);
                let brute = samples
                    .iter()
                    .map(|s| (s - p).norm())
                    .fold(Real::INFINITY, Real::min);
                // Sampling at 1/40 of an edge: the brute minimum is within that of the truth.
                assert!(sp.signed_distance.abs() <= brute + 1e-12);
                assert!(brute - sp.signed_distance.abs() <= 0.12 / 40.0, "{p:?}");
                assert_eq!(
                    sp.signed_distance < 0.0,
                    inside_brute(&m, &p),
                    "{p:?} {sp:?}"
                );
                assert_eq!(m.contains(&p), inside_brute(&m, &p));
            }
        }
    }

    #[test]
    fn projection_matches_parry_bit_for_bit() {
        let outline: Vec<Point2> = (0..80)
            .map(|i| {
                let a = TAU * i as Real / 80.0;
                let r = 0.05 + 0.012 * (5.0 * a).sin();
                Point2::new(r * a.cos(), r * a.sin())
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        for m in [
            Mesh::prism(&outline, 0.03).unwrap(),
            Mesh::l_bracket(0.12, 0.06, 0.08, 0.015).unwrap(),
            Mesh::cuboid(0.2, 0.1, 0.05).unwrap(),
        ] {
            let r = m.bounding_radius();
            let mut inside = 0;
            for k in 0..600 {
                // Near the surface (a vertex pushed off), or anywhere around the part.
                let p = if k % 2 == 0 {
                    let v = m.vertices()[rng.random_range(0..m.vertices().len())];
                    v + Vector3::new(
                        rng.random_range(-0.005..0.005),
                        rng.random_range(-0.005..0.005),
                        rng.random_range(-0.005..0.005),
                    )
                } else {
                    Point3::new(
                        rng.random_range(-1.5 * r..1.5 * r),
                        rng.random_range(-1.5 * r..1.5 * r),
                        rng.random_range(-0.5 * r..1.5 * r),
                    )
                };
                let got = m.project_with_location(&p).unwrap();
                let want = m
                    .trimesh()
                    .project_local_point_and_get_location_with_max_dist(&p, false, Real::MAX)
                    .unwrap();
                assert_eq!(got.0.point, want.0.point, "{p:?}");
                assert_eq!(got.0.is_inside, want.0.is_inside, "{p:?}");
                assert_eq!(got.1 .0, want.1 .0, "{p:?}");
                assert_eq!(format!("{:?}", got.1 .1), format!("{:?}", want.1 .1));
                inside += got.0.is_inside as usize;
            }
            assert!(inside > 30, "{inside}");
        }
    }

    #[test]
    fn normal_cones() {
        let m = Mesh::cuboid(2.0, 2.0, 2.0).unwrap();
        // Above the top face: the face normal.
        let sp = m.project(&Point3::new(0.2, 0.1, 3.0));
        assert!(matches!(sp.feature, MeshFeature::Face(_)));
        assert!(m.normal_cone_angle(sp.feature, &Vector3::z()) < 1e-12);
        // Beside the top +x edge: the arc between +x and +z.
        let sp = m.project(&Point3::new(1.5, 0.1, 2.5));
        assert!(matches!(sp.feature, MeshFeature::Edge(..)), "{sp:?}");
        let mid = Vector3::new(1.0, 0.0, 1.0).normalize();
        assert!(m.normal_cone_angle(sp.feature, &mid) < 1e-12);
        let off = Vector3::new(1.0, 0.3, 1.0).normalize();
        assert!((m.normal_cone_angle(sp.feature, &off) - (0.3 / 2f64.sqrt()).atan()).abs() < 1e-12);
        assert!(
            (m.normal_cone_angle(sp.feature, &-Vector3::x()) - std::f64::consts::PI / 2.0).abs()
                < 1e-12
        );
        // Off the top corner: the octant between +x, +y and +z.
        let sp = m.project(&Point3::new(1.5, 1.5, 2.5));
        assert!(matches!(sp.feature, MeshFeature::Vertex(_)), "{sp:?}");
        assert!(m.normal_cone_angle(sp.feature, &Vector3::new(1.0, 2.0, 3.0).normalize()) < 1e-12);
        let below = Vector3::new(1.0, 1.0, -0.5).normalize();
        let want = angle_between(&below, &Vector3::new(1.0, 1.0, 0.0).normalize());
        assert!((m.normal_cone_angle(sp.feature, &below) - want).abs() < 1e-12);
    }

    /// Brute-force reference of the cone angle: the minimum angle to dense convex
    /// combinations of the feature's normals.
    fn cone_brute(ms: &[Vector3], n: &Vector3) -> Real {
        let k = 60;
        let mut best = Real::INFINITY;
        for i in 0..ms.len() {
            let (a, b) = (ms[i], ms[(i + 1) % ms.len()]);
            let mean: Vector3 = ms.iter().sum::<Vector3>() / ms.len() as Real;
            for s in 0..=k {
                for t in 0..=k - s {
                    let (u, v) = (s as Real / k as Real, t as Real / k as Real);
                    let w = mean * (1.0 - u - v) + a * u + b * v;
                    if w.norm() > 1e-9 {
                        best = best.min(angle_between(n, &w));
                    }
                }
            }
        }
        best
    }

    #[test]
    fn cone_angle_against_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let m = Mesh::l_bracket(0.12, 0.06, 0.08, 0.015).unwrap();
        for _ in 0..150 {
            let feature = loop {
                let p = Point3::new(
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.06..0.06),
                    rng.random_range(0.0..0.1),
                );
                let sp = m.project(&p);
                if sp.signed_distance > 0.0 && !matches!(sp.feature, MeshFeature::Face(_)) {
                    break sp.feature;
                }
            };
            let n = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let ms = m.feature_normals(feature);
            let got = m.normal_cone_angle(feature, &n);
            let brute = cone_brute(&ms, &n);
            // Convex features only: outside points project onto convex edges and vertices.
            assert!(got <= brute + 1e-9, "{feature:?} {got} {brute}");
            assert!(brute - got < 0.03, "{feature:?} {got} {brute}");
        }
    }
}

//! A URDF's `<visual>` elements as triangle meshes, for drawing the robot as
//! its user knows it: `<mesh>` files in STL (stl_io) or OBJ (tobj), scaled
//! by the element's `scale`; `<box>` as its 12 triangles. Each mesh is in its
//! link's frame at the element's `<origin>`. A file that is missing, in
//! another format (DAE, …) or past the triangle budget, and the other
//! primitives (spheres, cylinders), are left out and listed in
//! [`UrdfVisuals::skipped`].
//!
//! A mesh's `filename` is found as ROS finds it: `package://NAME/rest` in a
//! folder `NAME` on `ROS_PACKAGE_PATH` or beside an ancestor of the URDF's
//! folder, `file://` as an absolute path, anything else relative to the
//! URDF's folder.

use crate::urdf::UrdfError;
use qpstack_core::{KinematicTree, LinkId, Pose};
use std::path::{Path, PathBuf};

/// One visual mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct VisualMesh {
    /// The link carrying it.
    pub link: LinkId,
    /// Its frame in the link's.
    pub offset: Pose,
    /// Its vertices (m, scaled), in its frame.
    pub vertices: Vec<[f32; 3]>,
    /// Three vertex indices per triangle.
    pub triangles: Vec<[u32; 3]>,
}

/// The meshes read from a URDF and the elements left out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct UrdfVisuals {
    /// One per `<visual>` drawn, in file order.
    pub meshes: Vec<VisualMesh>,
    /// `link: what, why` of each element left out.
    pub skipped: Vec<String>,
}

/// The `<visual>` elements of the URDF file at `path` on `tree`'s links,
/// at most `budget` triangles in all (a mesh that would pass it is left
/// out). A link missing from `tree` is an error naming it.
pub fn load_urdf_visuals(
    path: &Path,
    tree: &KinematicTree,
    budget: usize,
) -> Result<UrdfVisuals, UrdfError> {
    use urdf_rs::Geometry;
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let origin = path.display().to_string();
    let robot = crate::urdf::read_urdf(&text, &origin)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut out = UrdfVisuals::default();
    let mut triangles = 0usize;
    for link in &robot.links {
        for v in &link.visual {
            let mesh = match &v.geometry {
                Geometry::Mesh { filename, scale } => {
                    let scale = scale.map_or([1.0; 3], |s| *s);
                    read_mesh(&find(filename, dir), scale)
                        .map_err(|why| format!("mesh `{filename}`: {why}"))
                }
                Geometry::Box { size } => Ok(cuboid([size[0], size[1], size[2]])),
                Geometry::Sphere { .. } => Err("a sphere (not drawn)".into()),
                Geometry::Cylinder { .. } | Geometry::Capsule { .. } => {
                    Err("a cylinder (not drawn)".into())
                }
            };
            let (vertices, tris) = match mesh {
                Ok(m) if triangles + m.1.len() <= budget => m,
                Ok(m) => {
                    out.skipped.push(format!(
                        "{}: {} triangles past the budget of {budget}",
                        link.name,
                        m.1.len()
                    ));
                    continue;
                }
                Err(why) => {
                    out.skipped.push(format!("{}: {why}", link.name));
                    continue;
                }
            };
            let id = tree.link(&link.name).map_err(|e| UrdfError::Parse {
                origin: origin.clone(),
                message: format!("link `{}`, <visual>: {e}", link.name),
            })?;
            triangles += tris.len();
            out.meshes.push(VisualMesh {
                link: id,
                offset: Pose::from_xyz_rpy(*v.origin.xyz, *v.origin.rpy),
                vertices,
                triangles: tris,
            });
        }
    }
    Ok(out)
}

type Mesh = (Vec<[f32; 3]>, Vec<[u32; 3]>);

/// Where `filename` is, for a URDF in `dir`.
fn find(filename: &str, dir: &Path) -> PathBuf {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (package, inner) = rest.split_once('/').unwrap_or((rest, ""));
        let roots = std::env::var("ROS_PACKAGE_PATH").unwrap_or_default();
        let on_path = roots
            .split(':')
            .filter(|r| !r.is_empty())
            .map(PathBuf::from);
        let beside = dir.ancestors().map(Path::to_path_buf);
        return on_path
            .chain(beside)
            .flat_map(|r| [r.join(package), r.clone()])
            .find(|r| r.file_name().is_some_and(|n| n == package) && r.is_dir())
            .map_or_else(|| dir.join(inner), |r| r.join(inner));
    }
    match filename.strip_prefix("file://") {
        Some(absolute) => PathBuf::from(absolute),
        None => dir.join(filename),
    }
}

/// The triangles of the STL or OBJ file at `path`, scaled.
fn read_mesh(path: &Path, scale: [f64; 3]) -> Result<Mesh, String> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let (vertices, triangles): Mesh = match extension.as_deref() {
        Some("stl") => {
            let mut file = std::fs::File::open(path).map_err(|e| e.to_string())?;
            let mesh = stl_io::read_stl(&mut file).map_err(|e| e.to_string())?;
            let vertices = mesh.vertices.iter().map(|v| [v[0], v[1], v[2]]).collect();
            let triangles = mesh
                .faces
                .iter()
                .map(|f| f.vertices.map(|i| i as u32))
                .collect();
            (vertices, triangles)
        }
        Some("obj") => {
            let options = tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            };
            let (models, _materials) = tobj::load_obj(path, &options).map_err(|e| e.to_string())?;
            let mut vertices = Vec::new();
            let mut triangles = Vec::new();
            for m in models {
                let base = vertices.len() as u32;
                vertices.extend(m.mesh.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
                triangles.extend(
                    m.mesh
                        .indices
                        .chunks_exact(3)
                        .map(|t| [base + t[0], base + t[1], base + t[2]]),
                );
            }
            (vertices, triangles)
        }
        _ => return Err("not an STL or OBJ file".into()),
    };
    let n = vertices.len() as u32;
    if triangles.iter().flatten().any(|&i| i >= n) {
        return Err("a triangle names a vertex the file does not have".into());
    }
    let vertices = vertices
        .into_iter()
        .map(|v| [0, 1, 2].map(|k| (f64::from(v[k]) * scale[k]) as f32))
        .collect();
    Ok((vertices, triangles))
}

/// A box of extents `size`, centred on its frame, as 12 triangles facing out.
fn cuboid(size: [f64; 3]) -> Mesh {
    let h = size.map(|s| (s / 2.0) as f32);
    let vertices = (0..8)
        .map(|c| {
            [
                if c & 4 != 0 { h[0] } else { -h[0] },
                if c & 2 != 0 { h[1] } else { -h[1] },
                if c & 1 != 0 { h[2] } else { -h[2] },
            ]
        })
        .collect();
    let faces = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let triangles = faces
        .iter()
        .flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]])
        .collect();
    (vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    const URDF: &str = r#"<robot name="r">
  <link name="base"><visual><geometry><mesh filename="package://parts/meshes/cube.stl" scale="2 2 2"/></geometry></visual></link>
  <link name="arm">
    <visual><origin xyz="0 0 0.5" rpy="0 0 0"/><geometry><mesh filename="tri.obj"/></geometry></visual>
    <visual><geometry><box size="0.1 0.2 0.3"/></geometry></visual>
    <visual><geometry><mesh filename="part.dae"/></geometry></visual>
    <visual><geometry><sphere radius="0.1"/></geometry></visual>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>"#;

    const STL: &str = "solid cube\n\
facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n\
facet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\n\
endsolid cube\n";

    fn folder() -> PathBuf {
        let dir = std::env::temp_dir().join(format!("qpstack-visuals-{}", std::process::id()));
        let package = dir.join("parts").join("meshes");
        std::fs::create_dir_all(&package).unwrap();
        std::fs::create_dir_all(dir.join("robot")).unwrap();
        std::fs::write(package.join("cube.stl"), STL).unwrap();
        std::fs::write(
            dir.join("robot/tri.obj"),
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\n",
        )
        .unwrap();
        std::fs::write(dir.join("robot/r.urdf"), URDF).unwrap();
        dir
    }

    #[test]
    fn stl_obj_and_boxes_are_read_and_the_rest_listed() {
        let dir = folder();
        let path = dir.join("robot/r.urdf");
        let tree = crate::load_urdf(&path, &Default::default()).unwrap();
        let v = load_urdf_visuals(&path, &tree, 1000).unwrap();
        assert_eq!(v.meshes.len(), 3, "{:?}", v.skipped);
        // The STL, found in the package folder beside the URDF's, scaled by 2.
        assert_eq!(v.meshes[0].triangles.len(), 2);
        assert!(v.meshes[0].vertices.contains(&[2.0, 2.0, 0.0]));
        // The OBJ's quad, triangulated, at its origin.
        assert_eq!(v.meshes[1].triangles.len(), 2);
        assert_eq!(v.meshes[1].offset.translation.z, 0.5);
        // The box: 12 triangles within its half extents.
        assert_eq!(v.meshes[2].triangles.len(), 12);
        assert!(v.meshes[2].vertices.contains(&[0.05, 0.1, 0.15]));
        assert_eq!(v.skipped.len(), 2, "{:?}", v.skipped);
        assert!(v.skipped[0].contains("part.dae") && v.skipped[0].contains("not an STL or OBJ"));
        assert!(v.skipped[1].contains("sphere"));
        // A budget of 13 triangles keeps the STL and OBJ, then lists the box.
        let tight = load_urdf_visuals(&path, &tree, 13).unwrap();
        assert_eq!(tight.meshes.len(), 2);
        assert!(tight.skipped[0].contains("past the budget"));
        std::fs::remove_dir_all(dir).unwrap();
    }
}

//! The phantom's files: volume.tif, truth.tif, phantom.json (and cube.stl), all written
//! atomically through bbm-volume, plus the [`PhantomReport`] built from a scene.

use crate::geom::{self, V3};
use crate::render::{Rendered, ScanParams};
use crate::scene::{ContainerKind, Scene, SceneKind};
use crate::shape::Shape;
use bbm_contracts::phantom::*;
use bbm_contracts::ToolHeader;
use bbm_volume::{atomic, Volume, VolumeError};
use std::path::{Path, PathBuf};

/// Exact cube surface as a binary STL (12 triangles, µm, counter-clockwise seen from outside).
pub fn cube_stl_bytes(cube: &Shape) -> Option<Vec<u8>> {
    let corners = cube.cube_corners()?;
    let centre = cube.center_um();
    let mut tris: Vec<[V3; 3]> = Vec::new();
    for axis in 0..3 {
        let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            let pick = |u: usize, v: usize| corners[(side << axis) | (u << b) | (v << c)];
            let q = [pick(0, 0), pick(1, 0), pick(1, 1), pick(0, 1)];
            for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                let n = geom::cross(geom::sub(t[1], t[0]), geom::sub(t[2], t[0]));
                let face_mid = geom::scale(geom::add(geom::add(t[0], t[1]), t[2]), 1.0 / 3.0);
                if geom::dot(n, geom::sub(face_mid, centre)) < 0.0 {
                    tris.push([t[0], t[2], t[1]]);
                } else {
                    tris.push(t);
                }
            }
        }
    }
    let mut out = Vec::with_capacity(84 + 50 * tris.len());
    let mut header = [0u8; 80];
    let h = b"bbm-phantom cube, um, outward";
    header[..h.len()].copy_from_slice(h);
    out.extend_from_slice(&header);
    out.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in &tris {
        let n = geom::normalize(geom::cross(geom::sub(t[1], t[0]), geom::sub(t[2], t[0])));
        for v in std::iter::once(n).chain(t.iter().copied()) {
            for c in v {
                out.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    Some(out)
}

fn shape_params(s: &Shape) -> ShapeParams {
    match s {
        Shape::Sphere { center_um, radius_um } => ShapeParams::Sphere { center_um: *center_um, radius_um: *radius_um },
        Shape::Ellipsoid { center_um, semi_axes_um, rotation } => {
            ShapeParams::Ellipsoid { center_um: *center_um, semi_axes_um: *semi_axes_um, rotation_rows: rotation.0 }
        }
        Shape::Cube { center_um, edge_um, rotation } => {
            ShapeParams::Cube { center_um: *center_um, edge_um: *edge_um, rotation_rows: rotation.0 }
        }
        Shape::Rough(g) => ShapeParams::Rough {
            center_um: g.center_um,
            semi_axes_um: g.semi_axes_um,
            rotation_rows: g.rotation.0,
            modes: g
                .modes
                .iter()
                .map(|m| RoughModeParams { degree: m.degree, axis: m.axis, amplitude: m.amplitude })
                .collect(),
        },
    }
}

/// Voxels per label (index = label).
pub fn label_counts(truth: &Volume<u32>, n_grains: usize) -> Vec<u64> {
    let mut counts = vec![0u64; n_grains + 1];
    for &l in truth.data.iter() {
        if let Some(c) = counts.get_mut(l as usize) {
            *c += 1;
        }
    }
    counts
}

/// The phantom.json content for a rendered scene.
pub fn report(scene: &Scene, scan: &ScanParams, truth: &Volume<u32>, timings: PhantomTimings) -> PhantomReport {
    let counts = label_counts(truth, scene.grains.len());
    let p = &scene.params;
    let is = |k: SceneKind| p.kind == k;
    let rough = scene.grains.iter().any(|g| matches!(g, Shape::Rough(_)));
    let stacked = is(SceneKind::Column3) || is(SceneKind::Pack);
    PhantomReport {
        header: ToolHeader { tool: "bbm-phantom".into(), version: env!("CARGO_PKG_VERSION").into() },
        format_version: PHANTOM_FORMAT_VERSION,
        scene: p.kind.name().into(),
        seed: p.seed,
        parameters: PhantomParameters {
            voxel_um: scene.voxel_um,
            snr: scan.snr.is_finite().then_some(scan.snr),
            blur_sigma_vox: scan.blur_sigma_vox,
            poisson: scan.poisson,
            supersample: scan.supersample,
            size: is(SceneKind::Pack).then(|| scene.grid.shape_zyx[0]),
            grains: is(SceneKind::Pack).then_some(scene.grains.len()),
            neck_ratio: is(SceneKind::TwoGrains).then_some(p.neck_ratio),
            radius_ratio: is(SceneKind::TwoGrains).then_some(p.radius_ratio),
            grain_radius_um: is(SceneKind::TwoGrains).then_some(p.grain_radius_um),
            container: is(SceneKind::Pack)
                .then(|| if p.container == ContainerKind::Box { "box" } else { "cylinder" }.to_string()),
            contact_overlap_um: stacked.then_some(p.contact_overlap_vox * scene.voxel_um),
            roughness: rough.then_some(p.roughness),
        },
        volume: VolumeInfo {
            shape_zyx: scene.grid.shape_zyx,
            voxel_um: scene.voxel_um,
            origin_um: scene.grid.origin_um,
            dtype: "u16".into(),
            truth_dtype: if scene.grains.len() <= u16::MAX as usize { "u16" } else { "u32" }.into(),
        },
        grey_levels: GreyLevelsInfo {
            air: scan.grey.air,
            acrylic: scan.grey.acrylic,
            quartz: scan.grey.quartz,
            noise_sigma: if scan.snr.is_finite() { scan.noise_sigma() } else { 0.0 },
        },
        files: PhantomFiles {
            volume: "volume.tif".into(),
            truth: "truth.tif".into(),
            surface: is(SceneKind::Cube).then(|| "cube.stl".to_string()),
        },
        grains: scene
            .grains
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let bb = g.bounding_box();
                GrainTruth {
                    label: i as u32 + 1,
                    volume_um3: g.volume_um3(),
                    surface_area_um2: g.surface_area_um2(),
                    equivalent_diameter_um: g.equivalent_diameter_um(),
                    centroid_um: g.centroid_um(),
                    bbox_min_um: bb.min,
                    bbox_max_um: bb.max,
                    truth_voxels: counts[i + 1],
                    shape: shape_params(g),
                }
            })
            .collect(),
        contacts: scene
            .contacts
            .iter()
            .map(|c| ContactTruth {
                a: c.a as u32 + 1,
                b: c.b as u32 + 1,
                overlap_um: c.geometry.overlap_um,
                area_um2: c.geometry.area_um2,
                point_um: c.geometry.point_um,
                normal: c.geometry.normal,
            })
            .collect(),
        wall_contacts: scene
            .wall_contacts
            .iter()
            .map(|w| WallContactTruth {
                grain: w.grain as u32 + 1,
                wall: w.wall.into(),
                overlap_um: w.geometry.overlap_um,
                area_um2: w.geometry.area_um2,
                point_um: w.geometry.point_um,
            })
            .collect(),
        mold: scene.mold.map(|m| MoldGeometry {
            material: "acrylic".into(),
            axis_xy_um: m.axis_xy_um,
            inner_radius_um: m.inner_radius_um,
            outer_radius_um: m.outer_radius_um,
            bottom_plate_z_um: m.bottom_plate_z_um,
            top_plate_z_um: m.top_plate_z_um.is_finite().then_some(m.top_plate_z_um),
        }),
        container: scene.container.map(|c| ContainerGeometry {
            kind: if c.kind == ContainerKind::Box { "box" } else { "cylinder" }.into(),
            min_um: c.bounds.min,
            max_um: c.bounds.max,
            radius_um: (c.kind == ContainerKind::Cylinder).then(|| c.radius_um()),
        }),
        timings_s: timings,
    }
}

/// Paths of the written files.
#[derive(Debug, Clone)]
pub struct Written {
    pub volume: PathBuf,
    pub truth: PathBuf,
    pub report: PathBuf,
    pub surface: Option<PathBuf>,
}

/// Write volume.tif, truth.tif (u16 when the labels fit, else u32), cube.stl for the cube
/// scene, then phantom.json, each atomically, into the existing folder `dir`.
/// `report` is called after the volumes are written so that it can record the write time.
pub fn write_outputs(
    dir: &Path,
    scene: &Scene,
    rendered: &Rendered,
    report: impl FnOnce() -> PhantomReport,
) -> Result<Written, VolumeError> {
    let volume = dir.join("volume.tif");
    let truth = dir.join("truth.tif");
    let json = dir.join("phantom.json");
    bbm_volume::write_tiff(&rendered.grey, &volume)?;
    if scene.grains.len() <= u16::MAX as usize {
        let t = &rendered.truth;
        let small = Volume { data: t.data.mapv(|l| l as u16), spacing: t.spacing, origin: t.origin };
        bbm_volume::write_tiff(&small, &truth)?;
    } else {
        bbm_volume::write_tiff(&rendered.truth, &truth)?;
    }
    let mut surface = None;
    if scene.params.kind == SceneKind::Cube {
        if let Some(bytes) = cube_stl_bytes(&scene.grains[0]) {
            let path = dir.join("cube.stl");
            atomic::write_bytes_atomic(&path, &bytes)?;
            surface = Some(path);
        }
    }
    atomic::write_json_atomic(&json, &report())?;
    Ok(Written { volume, truth, report: json, surface })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Rotation;

    #[test]
    fn cube_stl_is_closed_outward_and_encloses_the_cube_volume() {
        let cube = Shape::Cube {
            center_um: [500.0; 3],
            edge_um: 1000.0,
            rotation: Rotation::about_axis([1.0, 2.0, 3.0], 0.3),
        };
        let b = cube_stl_bytes(&cube).unwrap();
        assert_eq!(b.len(), 84 + 12 * 50);
        assert_eq!(u32::from_le_bytes(b[80..84].try_into().unwrap()), 12);
        let f = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as f64;
        let mut vol = 0.0;
        for t in 0..12 {
            let o = 84 + 50 * t + 12;
            let v: Vec<V3> = (0..3).map(|k| [f(o + 12 * k), f(o + 12 * k + 4), f(o + 12 * k + 8)]).collect();
            vol += geom::dot(v[0], geom::cross(v[1], v[2])) / 6.0;
        }
        assert!((vol / 1e9 - 1.0).abs() < 1e-5, "{vol}");
    }
}

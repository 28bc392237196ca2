//! ImageJ/Fiji voxel-size metadata in TIFF.
//!
//! ImageJ stores the voxel size in three places, and Fiji, tifffile and bbm all follow it:
//! - XResolution / YResolution: pixels per unit (RATIONAL), so x_um = 1 / XResolution when the
//!   unit is micrometres; ResolutionUnit = 1 (none) because the unit is in the description;
//! - ImageDescription of page 0: `ImageJ=1.11a\nimages=N\nslices=N\nunit=micron\nspacing=Z\n`,
//!   where `spacing` is the z step in `unit`s.
//!
//! - the origin (centre of voxel (0,0,0)): ImageJ's `xorigin`/`yorigin`/`zorigin`, in voxels and with
//!   ImageJ's sign (a voxel index i sits at (i − xorigin)·x_um), so Fiji shows bbm's coordinates; and
//!   `bbm_origin_um=x,y,z`, the same in µm written exactly (ImageJ ignores keys it does not know), read
//!   first because the voxel form does not round-trip every f64.
//!
//! Without a length unit (ImageJ `unit=pixel`, no description and ResolutionUnit none, or no
//! resolution tags at all) the voxel size is unknown and read as 1 (one voxel = one length unit),
//! as Fiji shows it.

use crate::{Origin, Spacing};

/// Page-0 ImageDescription written by bbm (ImageJ's own layout, so Fiji reads the stack as z slices).
/// A nonzero origin adds ImageJ's origin keys and bbm's exact `bbm_origin_um` (module docs).
pub(crate) fn description(nz: usize, spacing: &Spacing, origin: &Origin) -> String {
    let mut s = String::from("ImageJ=1.11a\n");
    if nz > 1 {
        s.push_str(&format!("images={nz}\nslices={nz}\n"));
    }
    s.push_str(&format!("unit=micron\nspacing={}\nloop=false\n", fmt_f64(spacing.z_um)));
    if *origin != Origin::default() {
        // ImageJ: pixel i sits at (i − xorigin)·pixelWidth, so xorigin = −origin/pixelWidth.
        let px = |o: f64, w: f64| fmt_f64(if o == 0.0 { 0.0 } else { -o / w });
        s.push_str(&format!(
            "xorigin={}\nyorigin={}\nzorigin={}\n",
            px(origin.x_um, spacing.x_um),
            px(origin.y_um, spacing.y_um),
            px(origin.z_um, spacing.z_um)
        ));
        s.push_str(&format!(
            "bbm_origin_um={},{},{}\n",
            fmt_f64(origin.x_um),
            fmt_f64(origin.y_um),
            fmt_f64(origin.z_um)
        ));
    }
    s
}

/// Shortest decimal that round-trips (Rust's `Display` for f64 does this).
fn fmt_f64(v: f64) -> String {
    format!("{v}")
}

/// Best rational approximation n/d of `v` > 0 with n, d <= u32::MAX (continued fractions).
pub(crate) fn rational(v: f64) -> (u32, u32) {
    if !(v.is_finite() && v > 0.0) {
        return (0, 1);
    }
    let max = u32::MAX as f64;
    if v >= max {
        return (u32::MAX, 1);
    }
    let (mut h0, mut h1, mut k0, mut k1) = (0f64, 1f64, 1f64, 0f64);
    let mut x = v;
    let mut best = (v.round().max(1.0), 1.0);
    for _ in 0..64 {
        let a = x.floor();
        let h2 = a * h1 + h0;
        let k2 = a * k1 + k0;
        if h2 > max || k2 > max {
            break;
        }
        best = (h2, k2);
        if (h2 / k2 - v).abs() <= v * 1e-15 {
            break;
        }
        h0 = h1;
        h1 = h2;
        k0 = k1;
        k1 = k2;
        let f = x - a;
        if f < 1e-15 {
            break;
        }
        x = 1.0 / f;
    }
    (best.0 as u32, best.1 as u32)
}

/// XResolution/YResolution (pixels per micrometre) for a voxel edge of `um`: the rational 1/um.
pub(crate) fn resolution_for(um: f64) -> (u32, u32) {
    let (n, d) = rational(um);
    (d, n)
}

/// Parsed ImageJ description keys bbm uses.
#[derive(Debug, Default, Clone, PartialEq)]
pub(crate) struct ImageJInfo {
    pub unit: Option<String>,
    pub spacing: Option<f64>,
    pub images: Option<u64>,
    pub channels: Option<u64>,
    pub frames: Option<u64>,
    /// ImageJ's `xorigin`, `yorigin`, `zorigin` (voxels, ImageJ's sign); a missing one is 0.
    pub origin_voxels: Option<[f64; 3]>,
    /// bbm's exact `bbm_origin_um` (x, y, z).
    pub origin_um: Option<[f64; 3]>,
}

/// Parse an ImageJ ImageDescription; `None` if it is not one.
pub(crate) fn parse_description(desc: &str) -> Option<ImageJInfo> {
    if !desc.starts_with("ImageJ=") {
        return None;
    }
    let mut info = ImageJInfo::default();
    for line in desc.lines() {
        let Some((k, v)) = line.split_once('=') else { continue };
        let v = v.trim();
        match k.trim() {
            "unit" => info.unit = Some(v.to_string()),
            "spacing" => info.spacing = v.parse().ok(),
            "images" => info.images = v.parse().ok(),
            "channels" => info.channels = v.parse().ok(),
            "frames" => info.frames = v.parse().ok(),
            k @ ("xorigin" | "yorigin" | "zorigin") => {
                if let Ok(x) = v.parse::<f64>() {
                    let o = info.origin_voxels.get_or_insert([0.0; 3]);
                    o[usize::from(k.as_bytes()[0] - b'x')] = x;
                }
            }
            "bbm_origin_um" => {
                let xyz: Vec<f64> = v.split(',').filter_map(|t| t.trim().parse().ok()).collect();
                if let [x, y, z] = xyz[..] {
                    info.origin_um = Some([x, y, z]);
                }
            }
            _ => {}
        }
    }
    Some(info)
}

/// Micrometres per `unit` (ImageJ unit names as Fiji and tifffile write them), None if not a length.
pub(crate) fn um_per_unit(unit: &str) -> Option<f64> {
    let u = unit.trim().trim_matches('"');
    Some(match u {
        "micron" | "microns" | "um" | "µm" | "μm" | "\\u00B5m" | "\\u00b5m" | "micrometer" | "micrometre"
        | "micrometers" | "micrometres" => 1.0,
        "nm" | "nanometer" | "nanometre" => 1e-3,
        "mm" | "millimeter" | "millimetre" => 1e3,
        "cm" | "centimeter" | "centimetre" => 1e4,
        "m" | "meter" | "metre" => 1e6,
        "inch" | "inches" | "in" => 25_400.0,
        _ => return None,
    })
}

/// Voxel size from the tags of page 0.
/// `res_unit`: TIFF ResolutionUnit (1 none, 2 inch, 3 cm); `x_res`, `y_res`: pixels per unit.
pub(crate) fn spacing_from_tags(
    imagej: Option<&ImageJInfo>,
    res_unit: Option<u16>,
    x_res: Option<f64>,
    y_res: Option<f64>,
) -> Spacing {
    let unit_um = match imagej.and_then(|i| i.unit.as_deref()) {
        Some(u) => um_per_unit(u),
        None => match res_unit {
            Some(2) => Some(25_400.0),
            Some(3) => Some(10_000.0),
            _ => None,
        },
    };
    let Some(f) = unit_um else { return Spacing::default() };
    let edge = |r: Option<f64>| match r {
        Some(r) if r.is_finite() && r > 0.0 => Some(f / r),
        _ => None,
    };
    let x = edge(x_res);
    let y = edge(y_res).or(x);
    let x = x.or(y);
    let (Some(x), Some(y)) = (x, y) else { return Spacing::default() };
    let z = match imagej.and_then(|i| i.spacing) {
        Some(s) if s.is_finite() && s > 0.0 => s * f,
        _ => x,
    };
    Spacing { x_um: x, y_um: y, z_um: z }
}

/// The origin (centre of voxel (0,0,0), µm) from a parsed description and the file's spacing:
/// bbm's exact key if present, else ImageJ's origin in voxels, else zero. Non-finite values read as 0.
pub(crate) fn origin_from(info: Option<&ImageJInfo>, spacing: &Spacing) -> Origin {
    let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
    match info {
        Some(ImageJInfo { origin_um: Some([x, y, z]), .. }) => Origin { x_um: fin(*x), y_um: fin(*y), z_um: fin(*z) },
        Some(ImageJInfo { origin_voxels: Some([x, y, z]), .. }) => {
            let um = |o: f64, w: f64| if o == 0.0 { 0.0 } else { fin(-o * w) };
            Origin { x_um: um(*x, spacing.x_um), y_um: um(*y, spacing.y_um), z_um: um(*z, spacing.z_um) }
        }
        _ => Origin::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rational_is_exact_for_decimal_voxel_sizes() {
        for v in [1.98, 4.95, 0.5, 1.0, 3.0, 12.345, 1e-3, 250.0] {
            let (n, d) = rational(v);
            assert!(((n as f64 / d as f64) - v).abs() <= v * 1e-12, "{v}: {n}/{d}");
            let (rn, rd) = resolution_for(v);
            assert!((rd as f64 / rn as f64 - v).abs() <= v * 1e-12);
        }
    }

    #[test]
    fn description_round_trips_spacing() {
        let sp = Spacing { x_um: 2.0, y_um: 2.0, z_um: 4.95 };
        let d = description(7, &sp, &Origin::default());
        assert!(!d.contains("origin"), "a zero origin writes no origin keys: {d}");
        let info = parse_description(&d).unwrap();
        assert_eq!(info.images, Some(7));
        assert_eq!(info.spacing, Some(4.95));
        assert_eq!(um_per_unit(info.unit.as_deref().unwrap()), Some(1.0));
        let got = spacing_from_tags(Some(&info), Some(1), Some(0.5), Some(0.5));
        assert_eq!(got, sp);
    }

    #[test]
    fn description_round_trips_origin_exactly_and_in_imagej_form() {
        let sp = Spacing { x_um: 4.95, y_um: 4.95, z_um: 2.0 };
        let o = Origin { x_um: 1234.5678, y_um: -0.1, z_um: 0.0 };
        let d = description(3, &sp, &o);
        let info = parse_description(&d).unwrap();
        assert_eq!(origin_from(Some(&info), &sp), o);
        // Fiji and others write only ImageJ's keys: the voxel form, close to rounding.
        let ij = ImageJInfo { origin_um: None, ..info };
        let back = origin_from(Some(&ij), &sp);
        for (a, b) in [(back.x_um, o.x_um), (back.y_um, o.y_um), (back.z_um, o.z_um)] {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{back:?} vs {o:?}");
        }
        let fiji = parse_description("ImageJ=1.54f\nunit=micron\nxorigin=10\nzorigin=-2\n").unwrap();
        let got = origin_from(Some(&fiji), &Spacing { x_um: 2.0, y_um: 2.0, z_um: 3.0 });
        assert_eq!(got, Origin { x_um: -20.0, y_um: 0.0, z_um: 6.0 });
        assert_eq!(origin_from(None, &sp), Origin::default());
    }

    #[test]
    fn millimetre_unit_scales_and_missing_unit_gives_unit_voxels() {
        let info = parse_description("ImageJ=1.53t\nunit=mm\nspacing=0.002\n").unwrap();
        let s = spacing_from_tags(Some(&info), Some(1), Some(500.0), Some(500.0));
        assert!((s.x_um - 2.0).abs() < 1e-12 && (s.z_um - 2.0).abs() < 1e-9, "{s:?}");
        assert_eq!(spacing_from_tags(None, Some(1), Some(72.0), Some(72.0)), Spacing::default());
        assert_eq!(spacing_from_tags(None, None, None, None), Spacing::default());
    }
}

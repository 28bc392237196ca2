//! Property tests of the shape invariants the other stages rely on for ground truth.

use bbm_phantom::geom::{self, Rotation};
use bbm_phantom::{Class, RoughGrain, Shape};
use proptest::prelude::*;
use rand::SeedableRng;

fn any_shape() -> impl Strategy<Value = Shape> {
    let centre = prop::array::uniform3(-50.0f64..50.0);
    let axis = prop::array::uniform3(-1.0f64..1.0);
    (0usize..4, centre, axis, 0.0f64..3.0, 5.0f64..40.0, 0.5f64..1.0, 0.5f64..1.0, any::<u64>()).prop_map(
        |(kind, c, ax, ang, r, b, cc, seed)| {
            let rot = Rotation::about_axis([ax[0] + 1e-3, ax[1], ax[2]], ang);
            match kind {
                0 => Shape::sphere(c, r),
                1 => Shape::Ellipsoid { center_um: c, semi_axes_um: [r, r * b, r * cc], rotation: rot },
                2 => Shape::Cube { center_um: c, edge_um: r, rotation: rot },
                _ => {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                    Shape::Rough(RoughGrain::random(&mut rng, c, 2.0 * r, 0.06))
                }
            }
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn surface_points_are_on_the_zero_set_inside_the_box(s in any_shape()) {
        let bb = s.bounding_box();
        let c = s.center_um();
        for w in geom::fibonacci_sphere(64) {
            let p = s.surface_point(w);
            prop_assert!(s.gauge(p).abs() < 1e-9);
            prop_assert!(s.signed_um(p).abs() < 1e-6);
            prop_assert!((0..3).all(|i| p[i] >= bb.min[i] - 1e-9 && p[i] <= bb.max[i] + 1e-9));
            let inner = geom::add(c, geom::scale(geom::sub(p, c), 0.98));
            let outer = geom::add(c, geom::scale(geom::sub(p, c), 1.02));
            prop_assert!(s.contains(inner) && !s.contains(outer));
        }
    }

    #[test]
    fn classify_never_contradicts_the_signed_function(s in any_shape(), pts in prop::collection::vec(prop::array::uniform3(-120.0f64..120.0), 50), m in 0.0f64..5.0) {
        for p in pts {
            let sd = s.signed_um(p);
            match s.classify(p, m) {
                Class::Deep => prop_assert!(sd < 0.0),
                Class::Far => prop_assert!(sd > 0.0),
                Class::Near { signed_um, .. } => prop_assert!((signed_um - sd).abs() < 1e-9 && sd.abs() <= m + 1e-9),
            }
        }
    }

    #[test]
    fn translation_moves_volume_free_and_centroid_along(s in any_shape(), d in prop::array::uniform3(-30.0f64..30.0)) {
        let mut t = s.clone();
        t.translate(d);
        prop_assert!((t.volume_um3() - s.volume_um3()).abs() <= 1e-9 * s.volume_um3());
        let moved = geom::add(s.centroid_um(), d);
        prop_assert!(geom::norm(geom::sub(t.centroid_um(), moved)) < 1e-9);
    }
}

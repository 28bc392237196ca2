//! Where the time of one big grain goes (smoothing, sign clamp, one contour pass).
use bbm_surface::{field, mc};
use ndarray::Array3;
use std::time::Instant;
fn main() {
    let n = 168;
    let c = n as f64 / 2.0 - 0.3;
    let ind = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
        let (x, y, z) = (x as f64 - c, y as f64 - c, z as f64 - c);
        f32::from(u8::from((x * x + y * y / 0.8 + z * z / 0.6).sqrt() < 80.0))
    });
    let inside: Vec<bool> = ind.iter().map(|&v| v > 0.5).collect();
    let k = field::gaussian_kernel(0.7);
    let t = Instant::now();
    let s = field::smooth(ind, &k);
    println!("smooth {:.3} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let f = field::sign_preserving(&s, &inside, 0.47, 0.02);
    println!("sign clamp {:.3} s", t.elapsed().as_secs_f64());
    for _ in 0..3 {
        let t = Instant::now();
        let m = mc::marching_cubes(f.view(), 0.47, [1.0; 3], [0.0; 3]);
        println!("mc {:.3} s, {} tris", t.elapsed().as_secs_f64(), m.triangles.len());
    }
}

use glam::Vec3;
use metaray::{bvh::{self, BuildParams}, geometry::Ray, kernel::Kernel, model::Ball, trace::*};
fn main() {
    let mixed = vec![Ball::new(Vec3::ZERO, 1e-3, 1.0), Ball::new(Vec3::new(500.0, 0.0, 0.0), 1e3, 1.0)];
    let bvh = bvh::build(mixed, Kernel::Cubic, 0.5, &BuildParams::fast()).unwrap();
    println!("{:?}", bvh.nodes);
    let ray = Ray::new(Vec3::new(500.0, 0.0, 2000.0), Vec3::NEG_Z);
    println!("{:?}", bvh.nodes[0].bounds().ray_interval(&ray, 0.0, f32::INFINITY));
    for t in [1000.0, 1500.0, 2000.0f32] { println!("{t} {}", leaf_field(&bvh, &bvh.nodes[0], ray.at(t))); }
    println!("{:?}", closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false));
}

use metaray::{
    bvh,
    kernel::Kernel,
    scene::{demo_seed, swirling_clusters},
};
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200_000);
    let balls = swirling_clusters(n, demo_seed(n), 0.0);
    for _ in 0..8 {
        let b = bvh::build(
            balls.clone(),
            Kernel::Povray,
            0.5,
            &bvh::BuildParams::fast(),
        )
        .unwrap();
        println!(
            "{:.1} ms  dup {:.2}",
            b.stats.total_ms(),
            b.stats.duplication_factor
        );
    }
}

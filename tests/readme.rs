//! The README's examples work: its scene document builds a world that steps.

use pbf_sim::{Limits, Scene, SimParams, World, WorldStatus};

#[test]
fn the_readme_scene_example_builds_and_steps() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    let start = readme.find("```json\n").expect("a json block") + "```json\n".len();
    let end = start + readme[start..].find("```").expect("closed block");
    let scene: Scene = serde_json::from_str(&readme[start..end]).expect("the example parses");
    let mut world = World::new(scene, SimParams::default(), &Limits::default()).unwrap();
    let before = world.particle_count();
    for _ in 0..30 {
        world.step();
    }
    assert_eq!(*world.status(), WorldStatus::Running);
    assert_eq!(world.stats().outside, 0);
    assert!(world.particle_count() > before, "the emitter pours");
}

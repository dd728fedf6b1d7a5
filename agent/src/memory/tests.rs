//! Cognitive-map tests on ray-cast boxes (see [`super::synth`]).

use super::synth::{detections, look_at, render, SynthBox};
use super::*;
use crate::vlm::VlmImage;
use api::RgbImage;
use api::SensorSpec;
use glam::{Vec2, Vec3};
use std::collections::BTreeSet;

fn sensor() -> SensorSpec {
    SensorSpec { width: 160, height: 120, ..Default::default() }
}

fn chair(id: u32, x: f32, z: f32) -> SynthBox {
    SynthBox { id, category: "chair".into(), min: Vec3::new(x - 0.25, 0.0, z - 0.25), max: Vec3::new(x + 0.25, 0.9, z + 0.25) }
}

fn blank() -> VlmImage {
    VlmImage::new(RgbImage { width: 1, height: 1, rgb: vec![0; 3] })
}

/// Observe `boxes` from each viewpoint (looking at `target`), one frame each.
fn observe(map: &mut CognitiveMap, boxes: &[SynthBox], views: &[(f32, f32)], target: (f32, f32), step0: u32) -> Vec<UpdateReport> {
    let s = sensor();
    views
        .iter()
        .enumerate()
        .map(|(k, &from)| {
            let pose = look_at(from, target);
            let (depth, ids) = render(boxes, &s, &pose);
            let dets = detections(boxes, &ids, s.width, 20, 0.8);
            assert!(!dets.is_empty(), "viewpoint {from:?} sees nothing");
            map.update(&dets, &depth, &s, &pose, step0 + k as u32, &mut blank)
        })
        .collect()
}

#[test]
fn one_object_from_four_viewpoints_is_one_confirmed_node() {
    let mut map = CognitiveMap::new(&MemoryConfig::default());
    map.reset(&[]);
    let boxes = [chair(1, 0.0, -3.0)];
    // Front, right, back, left, 2 m away: the visible faces differ, the top and corners overlap.
    let views = [(0.0, -1.0), (2.0, -3.0), (0.0, -5.0), (-2.0, -3.0)];
    let reps = observe(&mut map, &boxes, &views, (0.0, -3.0), 0);
    assert_eq!(map.candidates().len(), 1, "all four views fused into one candidate");
    assert!(reps[..3].iter().all(|r| r.confirmed.is_empty()), "not a node before the 4th observation");
    assert_eq!(reps[3].confirmed, vec![0]);
    let nodes: Vec<&ObjectNode> = map.nodes().collect();
    assert_eq!(nodes.len(), 1);
    let n = nodes[0];
    assert_eq!(n.category, "chair");
    assert_eq!(n.observations, 4);
    assert!((n.center - Vec2::new(0.0, -3.0)).length() < 0.15, "centre {:?}", n.center);
    assert_eq!(n.views.len(), 4);
    assert!(n.views.windows(2).all(|w| w[0].quality >= w[1].quality), "views ranked best first");
    assert_eq!(map.by_category("chair").count(), 1);
    assert_eq!(map.within_radius(Vec2::new(0.0, -3.5), 1.0).count(), 1);
    assert_eq!(map.in_region(Vec2::new(1.0, -4.0), Vec2::new(2.0, -2.0)).count(), 0);
}

#[test]
fn two_chairs_one_metre_apart_are_two_nodes() {
    let mut map = CognitiveMap::new(&MemoryConfig::default());
    map.reset(&[]);
    let boxes = [chair(1, -0.5, -3.0), chair(2, 0.5, -3.0)];
    let views = [(0.0, -0.8), (0.3, -0.9), (-0.3, -0.9), (0.0, -1.2)];
    observe(&mut map, &boxes, &views, (0.0, -3.0), 0);
    let mut centers: Vec<f32> = map.by_category("chair").map(|n| n.center.x).collect();
    centers.sort_by(f32::total_cmp);
    assert_eq!(centers.len(), 2, "candidates: {:?}", map.candidates().iter().map(|c| (c.center, c.observations)).collect::<Vec<_>>());
    assert!((centers[0] + 0.5).abs() < 0.15 && (centers[1] - 0.5).abs() < 0.15, "{centers:?}");
}

#[test]
fn a_single_spurious_detection_never_becomes_a_node() {
    let mut map = CognitiveMap::new(&MemoryConfig::default());
    map.reset(&[]);
    let s = sensor();
    let real = [chair(1, 0.0, -3.0)];
    let ghost = SynthBox { id: 9, category: "toilet".into(), min: Vec3::new(1.0, 0.0, -2.6), max: Vec3::new(1.4, 0.4, -2.2) };
    for step in 0..10u32 {
        let pose = look_at((0.1 * step as f32, -0.5), (0.0, -3.0));
        let scene: Vec<SynthBox> = if step == 3 { vec![real[0].clone(), ghost.clone()] } else { real.to_vec() };
        let (depth, ids) = render(&scene, &s, &pose);
        let dets = detections(&scene, &ids, s.width, 20, 0.8);
        map.update(&dets, &depth, &s, &pose, step, &mut blank);
    }
    assert_eq!(map.candidates().len(), 2, "the ghost is a candidate");
    assert_eq!(map.nodes().count(), 1);
    assert_eq!(map.by_category("toilet").count(), 0, "seen once: never a node");
    assert_eq!(map.by_category("chair").next().unwrap().observations, 10);
}

#[test]
fn vocabulary_filters_categories() {
    let mut map = CognitiveMap::new(&MemoryConfig::default());
    map.reset(&["sofa".to_string()]);
    observe(&mut map, &[chair(1, 0.0, -3.0)], &[(0.0, -1.0)], (0.0, -3.0), 0);
    assert!(map.candidates().is_empty());
}

#[test]
fn s_spa_on_a_hand_made_map() {
    let mut map = CognitiveMap::new(&MemoryConfig::default());
    map.reset(&[]);
    let bed = map.insert_node("bed", Vec2::new(0.0, 0.0));
    map.insert_node("nightstand", Vec2::new(0.8, 0.0));
    map.insert_node("lamp", Vec2::new(0.9, 0.3));
    map.insert_node("chair", Vec2::new(-1.2, 0.5));
    map.insert_node("toilet", Vec2::new(4.0, 0.0)); // outside r
    let bed2 = map.insert_node("bed", Vec2::new(4.5, 0.5));
    let r = 1.5;
    let n = map.neighbour_categories(bed, r);
    assert_eq!(n, ["chair", "lamp", "nightstand"].iter().map(|s| s.to_string()).collect::<BTreeSet<_>>());
    let c_llm: Vec<String> = ["nightstand", "lamp", "wardrobe"].iter().map(|s| s.to_string()).collect();
    // {chair, lamp, nightstand} ∩ {nightstand, lamp, wardrobe} = 2; ∪ = 4.
    assert!((s_spa(&n, &c_llm) - 0.5).abs() < 1e-12);
    // The other bed only has the toilet nearby.
    assert_eq!(s_spa(&map.neighbour_categories(bed2, r), &c_llm), 0.0);
}

//! The image-grounded oracle VLM: its verification rates, presence from what the views show and the priors,
//! determinism, independence from where the goal is out of view, and its double check on text goals.

use super::*;

fn vis(id: u32, category: &str, room: &str, min: [f32; 3], max: [f32; 3], color: &str) -> VisibleInstance {
    let mut attributes = BTreeMap::new();
    attributes.insert("color".to_string(), color.to_string());
    VisibleInstance {
        id,
        category: category.into(),
        room: Some(room.into()),
        attributes,
        aabb_min: Vec3::from_array(min),
        aabb_max: Vec3::from_array(max),
        pixels: 0,
    }
}

/// Brown chair 1 by brown table 3 in the living room; red chair 2; white bed 4 and nightstand 5 in the bedroom.
fn instances() -> Vec<VisibleInstance> {
    vec![
        vis(1, "chair", "living room", [0.0, 0.0, -3.0], [0.5, 0.9, -2.5], "brown"),
        vis(2, "chair", "living room", [3.0, 0.0, -3.0], [3.5, 0.9, -2.5], "red"),
        vis(3, "table", "living room", [0.6, 0.0, -3.2], [1.6, 0.75, -2.4], "brown"),
        vis(4, "bed", "bedroom", [8.0, 0.0, -3.0], [10.0, 0.6, -1.0], "white"),
        vis(5, "nightstand", "bedroom", [7.4, 0.0, -3.0], [7.9, 0.5, -2.5], "white"),
    ]
}

/// A 40×30 view in which the listed instances each fill a band of columns (the first one the centre), with
/// the oracle view the runner would attach: the ids and the visible instances.
fn view(ids: &[u32], seed: u8) -> VlmImage {
    let (w, h) = (40u32, 30u32);
    let mut buf = vec![0u32; (w * h) as usize];
    let bands = [15u32, 0, 30, 8, 23];
    for (k, id) in ids.iter().enumerate() {
        for y in 0..h {
            for x in bands[k]..(bands[k] + 7).min(w) {
                buf[(y * w + x) as usize] = *id;
            }
        }
    }
    let visible: Vec<VisibleInstance> = instances()
        .into_iter()
        .filter(|i| ids.contains(&i.id))
        .map(|mut i| {
            i.pixels = buf.iter().filter(|&&v| v == i.id).count() as u32;
            i
        })
        .collect();
    let o = api::OracleImage { scene: "test".into(), width: w, height: h, instance_ids: buf, visible };
    VlmImage::new(image(w, h, seed)).with_oracle(Some(&o.view()))
}

/// Priors in which chairs share rooms with tables and beds with nightstands.
fn priors() -> priors::PriorSet {
    use priors::RoomContents;
    let r =
        |scene: &str, room: &str, c: &[&str]| RoomContents { scene: scene.into(), room: room.into(), categories: c.iter().map(|x| x.to_string()).collect() };
    priors::PriorSet::from_rooms(&[
        r("a", "living room", &["chair", "table", "sofa"]),
        r("a", "bedroom", &["bed", "nightstand"]),
        r("b", "dining room", &["chair", "table"]),
        r("b", "bedroom", &["bed", "nightstand", "lamp"]),
        r("c", "living room", &["sofa", "tv_monitor", "table", "chair"]),
    ])
}

fn oracle(cfg: OracleConfig) -> OracleVlm {
    OracleVlm::with_priors(cfg, priors())
}

#[test]
fn vlm_oracle_verification_rates() {
    let ctx = CallContext::seeded(0);
    let goal_img = view(&[1, 3], 0);
    let trials = 2000;
    let cfg = OracleConfig::default();
    let (mut tp, mut fp, mut dc_tp, mut dc_fp) = (0, 0, 0, 0);
    let mut conf = [0.0f64; 2]; // summed double-check confidence of (no match, match) answers
    let goal = Goal { category: "chair".into(), intrinsic: Some("color: brown (chair)".into()), extrinsic: Some("in the living room; near table".into()) };
    for seed in 0..trials {
        let vlm = oracle(OracleConfig { seed, ..cfg.clone() });
        let with_goal = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[1, 3], 1) };
        let with_other = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[2], 2) };
        tp += vlm.ask(&with_goal, &ctx).unwrap().is_match as u32;
        fp += vlm.ask(&with_other, &ctx).unwrap().is_match as u32;
        let a = vlm.ask(&DoubleCheckRequest { goal: goal.clone(), observation: view(&[1, 3], 1) }, &ctx).unwrap();
        dc_tp += a.is_match as u32;
        conf[a.is_match as usize] += a.confidence.unwrap();
        dc_fp += vlm.ask(&DoubleCheckRequest { goal: goal.clone(), observation: view(&[2], 2) }, &ctx).unwrap().is_match as u32;
    }
    let rate = |n: u32| n as f64 / trials as f64;
    // Binomial σ at n = 2000 and p = 0.9 is 0.0067: allow 4σ. The red chair shares no attribute with the brown
    // goal chair, so it is confused at fp_rate.
    assert!((rate(tp) - cfg.tp_rate).abs() < 0.03, "TP rate {}", rate(tp));
    assert!((rate(fp) - cfg.fp_rate).abs() < 0.03, "FP rate {}", rate(fp));
    // The double check reads G's text against the view: the brown chair by the table fits, the lone red chair not.
    assert!(rate(dc_tp) > 0.95, "double-check TP rate {}", rate(dc_tp));
    assert!(rate(dc_fp) < 0.1, "double-check FP rate {}", rate(dc_fp));
    assert!(conf[1] / dc_tp as f64 > 0.8, "{conf:?}");
    // The episode seed (CallContext::seed) decorrelates draws as the oracle seed does.
    let vlm = oracle(cfg.clone());
    let req = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[1, 3], 1) };
    let hits = (0..trials).filter(|&s| vlm.ask(&req, &CallContext::seeded(s)).unwrap().is_match).count();
    assert!((hits as f64 / trials as f64 - cfg.tp_rate).abs() < 0.03, "TP rate over episode seeds {hits}/{trials}");
    // No chair in view at all: fp_rate_other.
    let vlm = oracle(OracleConfig { fp_rate_other: 0.0, ..cfg.clone() });
    let none = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[4, 5], 3) };
    assert!(!vlm.ask(&none, &ctx).unwrap().is_match);
    // Configured rates are the rates: a perfect oracle.
    let perfect = oracle(OracleConfig { tp_rate: 1.0, fp_rate: 0.0, ..cfg });
    for s in 0..50 {
        assert!(
            perfect
                .ask(&InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[1], s) }, &ctx)
                .unwrap()
                .is_match
        );
        assert!(
            !perfect
                .ask(&InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[2], s) }, &ctx)
                .unwrap()
                .is_match
        );
    }
}

#[test]
fn vlm_oracle_presence_comes_from_what_the_views_show_and_the_priors() {
    let goal = Goal { category: "chair".into(), intrinsic: None, extrinsic: Some("next to a table".into()) };
    let (mut table, mut bedroom, mut chair) = (0.0, 0.0, 0.0);
    let n = 300;
    for seed in 0..n {
        let vlm = oracle(OracleConfig { seed, ..Default::default() });
        let ctx = CallContext::seeded(0);
        let r = |ids: &[u32]| ReexplorationRequest { goal: goal.clone(), anchor_category: "table".into(), views: vec![view(ids, 4)] };
        table += vlm.ask(&r(&[3]), &ctx).unwrap().likelihood;
        bedroom += vlm.ask(&r(&[4, 5]), &ctx).unwrap().likelihood;
        chair += vlm.ask(&PresenceInferenceRequest { goal: goal.clone(), context_objects: vec![], views: vec![view(&[2], 4)] }, &ctx).unwrap().likelihood;
    }
    let (table, bedroom, chair) = (table / n as f64, bedroom / n as f64, chair / n as f64);
    // P(chair | table in the room) = (3 + 0.5) / (3 + 1) in the priors; chairs were never in a bedroom.
    assert!(table > 0.7 && bedroom < 0.35, "table {table:.3} bedroom {bedroom:.3}");
    assert!(chair > 0.8, "a chair in view: {chair:.3}");
    // Above and below the paper's τ_ree = 0.5 on average.
    assert!(table > 0.5 && bedroom < 0.5);
    // Without an oracle view the oracle cannot see: a typed error (the agent falls back).
    let blind = ReexplorationRequest { goal, anchor_category: "table".into(), views: vec![VlmImage::new(image(8, 8, 0))] };
    assert!(matches!(oracle(OracleConfig::default()).ask(&blind, &CallContext::default()).unwrap_err(), VlmError::Unanswerable(_)));
}

#[test]
fn vlm_oracle_answers_every_prompt_and_is_deterministic() {
    let ctx = CallContext::seeded(0);
    let vlm = oracle(OracleConfig::default());
    let report = check::run_check(&vlm, image(40, 30, 5));
    // The check image carries no oracle view: prompts about what an image shows are unanswerable; those the
    // priors or the text answer do answer.
    for e in &report.entries {
        let from_priors_or_text = matches!(e.kind, PromptKind::GoalRoom | PromptKind::CooccurringObjects | PromptKind::DescriptionObjects);
        assert_eq!(e.ok, from_priors_or_text, "{:?}", e);
    }
    // With oracle views, every view-based prompt answers from what the view shows.
    let v = view(&[1, 3], 7);
    let room = vlm.ask(&ObservationRoomRequest { image: v.clone(), rooms: default_rooms() }, &ctx).unwrap();
    assert!(room.room.is_some());
    let det = vlm.ask(&ObjectDetectionRequest { image: v.clone(), candidates: vec!["table".into(), "bed".into()], target: "chair".into() }, &ctx).unwrap();
    assert!(det.objects.contains(&"chair".to_string()));
    let perfect =
        oracle(OracleConfig { score_noise: 0.0, attribute_dropout: 0.0, detection_miss: 0.0, fp_rate_other: 0.0, room_error: 0.0, ..Default::default() });
    let det = perfect.ask(&ObjectDetectionRequest { image: v.clone(), candidates: vec!["table".into(), "bed".into()], target: "chair".into() }, &ctx).unwrap();
    assert_eq!(det.objects, vec!["table".to_string(), "chair".to_string()]);
    assert_eq!(perfect.ask(&ObservationRoomRequest { image: v.clone(), rooms: default_rooms() }, &ctx).unwrap().room.as_deref(), Some("living room"));
    // The goal image's target is the instance under its centre (chair 1); its neighbours come from the image.
    let attrs = perfect.ask(&AttributeExtractionRequest { target: "chair".into(), image: Some(v.clone()), text: None }, &ctx).unwrap();
    assert!(attrs.intrinsic.contains("brown") && attrs.extrinsic.contains("living room") && attrs.extrinsic.contains("table"), "{attrs:?}");
    let tc = perfect.ask(&TargetCategoryRequest { image: Some(v.clone()), text: None, categories: vec!["table".into(), "chair".into()] }, &ctx).unwrap();
    assert_eq!(tc.category.as_deref(), Some("chair"), "the instance under the goal image's centre");
    let tc = perfect
        .ask(&TargetCategoryRequest { image: None, text: Some("The table by the brown chair.".into()), categories: vec!["chair".into(), "table".into()] }, &ctx)
        .unwrap();
    assert_eq!(tc.category.as_deref(), Some("table"), "the first category the description names");
    let lm = perfect.ask(&KeyLandmarksRequest { image: v.clone(), target: Some("chair".into()), vocabulary: None }, &ctx).unwrap();
    assert_eq!(lm.objects, vec!["table".to_string()]);
    // Co-occurrence and the goal room come from the priors, not from any scene's layout.
    let co = perfect.ask(&CooccurringObjectsRequest { category: "bed".into(), max_objects: 5, vocabulary: None }, &ctx).unwrap();
    assert_eq!(co.objects, vec!["nightstand".to_string(), "lamp".to_string()]);
    let gr = perfect.ask(&GoalRoomRequest { category: "bed".into(), image: None, text: None, rooms: default_rooms() }, &ctx).unwrap();
    assert_eq!(gr.best(), Some("bedroom"));
    let text = "The brown chair next to the table, near two lamps.";
    let desc = perfect.ask(&DescriptionObjectsRequest { category: "chair".into(), text: text.into(), vocabulary: None }, &ctx).unwrap();
    assert_eq!(desc.objects, vec!["table".to_string(), "lamp".to_string()]);
    let vocab = Some(vec!["lamp".to_string(), "table".to_string(), "bed".to_string()]);
    let desc = perfect.ask(&DescriptionObjectsRequest { category: "chair".into(), text: text.into(), vocabulary: vocab }, &ctx).unwrap();
    assert_eq!(desc.objects, vec!["table".to_string(), "lamp".to_string()]);
    // Re-validation: the view whose chair fits G's attributes and context scores higher.
    let g = Goal { category: "chair".into(), intrinsic: Some("color: brown".into()), extrinsic: Some("near table".into()) };
    let sim_goal = perfect.ask(&RevalidationRequest { goal: g.clone(), views: vec![view(&[1, 3], 1)] }, &ctx).unwrap();
    let sim_other = perfect.ask(&RevalidationRequest { goal: g, views: vec![view(&[2], 1)] }, &ctx).unwrap();
    assert!(sim_goal.s_int > sim_other.s_int && sim_goal.s_ext > sim_other.s_ext, "{sim_goal:?} {sim_other:?}");
    // Same seed and request: the same answer.
    let req = DoubleCheckRequest { goal: Goal::category("chair"), observation: v.clone() };
    assert_eq!(vlm.ask(&req, &ctx).unwrap(), oracle(OracleConfig::default()).ask(&req, &ctx).unwrap());
    let info = build(&VlmConfig::default()).unwrap().info();
    assert_eq!(info.backend, "oracle");
    assert!(info.label().starts_with("oracle (image-grounded, seed 0"), "{}", info.label());
}

/// The oracle sees only what the prompt's images show: two scenes that differ only in where the goal chair
/// stands out of view (behind the camera, or in another room) give the same answers to every prompt, from the
/// same rendered view through the runner's oracle view.
#[test]
fn vlm_oracle_answers_the_same_whatever_the_goal_does_out_of_view() {
    use sim::scene::shapes::{box_mesh, floor_quad, scene_from};
    use sim::scene::{Aabb, Instance, Region, Scene, SemanticScene};
    let scene_with_goal_at = |goal: Aabb| -> Scene {
        let chair = Aabb { min: Vec3::new(-0.3, 0.0, -3.0), max: Vec3::new(0.3, 0.9, -2.4) };
        let table = Aabb { min: Vec3::new(0.5, 0.0, -3.2), max: Vec3::new(1.5, 0.75, -2.4) };
        let meshes = vec![
            floor_quad(-8.0, -8.0, 8.0, 8.0, 0.0, 0),
            box_mesh(chair.min, chair.max, 1, 1),
            box_mesh(table.min, table.max, 2, 3),
            box_mesh(goal.min, goal.max, 1, 2),
        ];
        let mut s = scene_from(meshes, &[[0.6, 0.6, 0.6, 1.0], [0.5, 0.3, 0.2, 1.0], [0.4, 0.25, 0.1, 1.0]]);
        let inst = |id: u32, cat: &str, aabb: Aabb, color: &str| Instance {
            id,
            category: cat.into(),
            raw_category: cat.into(),
            name: format!("{cat}_{id}"),
            region: Some(0),
            aabb,
            attributes: [("color".to_string(), color.to_string())].into_iter().collect(),
        };
        s.semantics = SemanticScene {
            instances: vec![inst(1, "chair", chair, "brown"), inst(2, "chair", goal, "brown"), inst(3, "table", table, "brown")],
            regions: vec![Region { id: 0, name: "living room".into(), aabb: None }],
        };
        s
    };
    let behind = Aabb { min: Vec3::new(-0.3, 0.0, 3.0), max: Vec3::new(0.3, 0.9, 3.6) };
    let far_left = Aabb { min: Vec3::new(-7.0, 0.0, 1.0), max: Vec3::new(-6.4, 0.9, 1.6) };
    let answers = |goal: Aabb| {
        let mut w = crate::testing::TestWorld::new(scene_with_goal_at(goal), 160, 120);
        let (rgb, _, ids) = w.observe(Vec3::ZERO, 0.0);
        assert!(!ids.contains(&2), "the goal chair is out of view");
        let visible = w.oracle_visible(&ids, Vec3::ZERO, 0.0);
        assert!(visible.iter().any(|v| v.id == 1) && visible.iter().all(|v| v.id != 2));
        let o = api::OracleImage { scene: "same".into(), width: 160, height: 120, instance_ids: ids, visible };
        let img = VlmImage::new(RgbImage { width: 160, height: 120, rgb }).with_oracle(Some(&o.view()));
        let r = check::run_check_image(&oracle(OracleConfig::default()), img);
        r.entries.into_iter().map(|e| (e.kind, e.ok, e.answer)).collect::<Vec<_>>()
    };
    let (a, b) = (answers(behind), answers(far_left));
    assert!(a.iter().filter(|e| e.1).count() >= 10, "most prompts answer from the view: {a:?}");
    assert_eq!(a, b);
}

/// The double check on the bundled TN episodes' real descriptions and the homes' real annotations (Sweet Home
/// 3D: `catalog_id`, `color`, `size_m`, `type`): a noiseless oracle shown the goal instance alone accepts it at
/// the paper's τ_t = 0.7, and rejects every other instance of its category that has another colour or stands in
/// another type of room. (Before the intrinsic match ignored unmentioned attributes, the goal itself scored ≈ 0.5: its
/// id, size and type are never in the text.)
#[test]
fn oracle_double_check_accepts_the_described_instance_and_rejects_look_alikes() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let ds = bench::task::Dataset::load(&root.join("episodes/tn/val_mini")).unwrap();
    // The bundled priors, as runs use them (they know the homes' room types).
    let perfect = OracleVlm::new(OracleConfig {
        score_noise: 0.0,
        attribute_dropout: 0.0,
        detection_miss: 0.0,
        fp_rate_other: 0.0,
        room_error: 0.0,
        ..Default::default()
    })
    .unwrap();
    let ctx = CallContext::seeded(0);
    let (mut goals, mut others) = (0, 0);
    for ep in &ds.episodes {
        let stem = ep.scene_stem();
        let sem: Value = serde_json::from_str(&std::fs::read_to_string(root.join(format!("scenes/{stem}/{stem}.semantic.json"))).unwrap()).unwrap();
        let rooms: BTreeMap<u64, String> =
            sem["regions"].as_array().unwrap().iter().map(|r| (r["id"].as_u64().unwrap(), r["name"].as_str().unwrap_or("").to_lowercase())).collect();
        let inst = |v: &Value| {
            let p = |k: &str| Vec3::from_array(serde_json::from_value::<[f32; 3]>(v["aabb"][k].clone()).unwrap());
            VisibleInstance {
                id: v["id"].as_u64().unwrap() as u32,
                category: v["category"].as_str().unwrap().into(),
                room: v["region"].as_u64().and_then(|r| rooms.get(&r)).cloned(),
                attributes: serde_json::from_value(v["attributes"].clone()).unwrap(),
                aabb_min: p("min"),
                aabb_max: p("max"),
                pixels: 0,
            }
        };
        let all: Vec<VisibleInstance> = sem["instances"].as_array().unwrap().iter().map(inst).collect();
        let goal_id: u32 = ep.goal_object_id.as_deref().unwrap().parse().unwrap();
        let g = all.iter().find(|i| i.id == goal_id).unwrap();
        let text = &ds.text_goals[&ep.goal_key().unwrap()];
        let full = format!("{} {}", text.intrinsic_attributes, text.extrinsic_attributes);
        let goal = Goal { category: g.category.clone(), intrinsic: Some(full.clone()), extrinsic: Some(full.clone()) };
        let check = |i: &VisibleInstance| {
            let a = perfect.ask(&DoubleCheckRequest { goal: goal.clone(), observation: alone(i) }, &ctx).unwrap();
            a.is_match && a.confidence.unwrap() >= 0.7
        };
        assert!(check(g), "{}: the goal {} ({:?}, {:?}) fails the double check of \"{full}\"", ep.key(), g.id, g.attributes, g.room);
        goals += 1;
        for o in all.iter().filter(|o| o.id != g.id && o.category == g.category) {
            // Another bedroom of the same home is not something a view shows ("bedroom #2" vs "#3"): room types.
            let rt = |i: &VisibleInstance| i.room.as_deref().map(priors::room_type);
            if o.attributes.get("color") != g.attributes.get("color") || rt(o) != rt(g) {
                assert!(!check(o), "{}: {} ({:?}, {:?}) passes for \"{full}\"", ep.key(), o.id, o.attributes, o.room);
                others += 1;
            }
        }
    }
    assert!(goals >= 20 && others > 0, "{goals} goals, {others} look-alikes");
}

/// A 40×30 view filled by one instance, with its oracle view.
fn alone(i: &VisibleInstance) -> VlmImage {
    let (w, h) = (40u32, 30u32);
    let buf = vec![i.id; (w * h) as usize];
    let v = VisibleInstance { pixels: w * h, ..i.clone() };
    let o = api::OracleImage { scene: "test".into(), width: w, height: h, instance_ids: buf, visible: vec![v] };
    VlmImage::new(image(w, h, 0)).with_oracle(Some(&o.view()))
}

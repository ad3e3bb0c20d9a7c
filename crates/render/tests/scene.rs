//! Scene pictures: element counts per kind, colours by type, PNG size and content, degenerate
//! inputs and errors, and the real WOMD/AV2 scenes when `../shared` is present.

mod common;

use render::raster::DecodedPng;
use render::{
    Centre, Radius, RenderError, SceneRender, Targets, render_scene_png, render_scene_svg,
};
use scene::{MapFeatureType, Scenario};

fn count(svg: &str, class: &str) -> usize {
    svg.matches(&format!("class=\"{class}\"")).count()
}

/// A view that shows the whole tiny scene at 10 px/m around the origin.
fn whole_tiny() -> SceneRender {
    SceneRender {
        centre: Centre::Point { x: 0.0, y: 0.0 },
        radius: Radius::Metres(50.0),
        ..Default::default()
    }
}

#[test]
fn svg_has_one_element_per_map_feature_and_agent() {
    let s = common::tiny_scene();
    let p = common::fake_predictions(&s, 6, 5);
    let opts = SceneRender {
        radius: Radius::Metres(80.0),
        ..whole_tiny()
    };
    let svg = render_scene_svg(&s, Some(&p), &opts).unwrap();
    for (class, n) in [
        ("lane", 2),
        ("road-line", 1),
        ("road-edge", 2),
        ("crosswalk", 1),
        ("speed-bump", 1),
        ("driveway", 1),
        ("drivable-area", 1),
        ("stop-sign", 1),
        ("agent", 5),
        ("past", 1),
        ("future", 1),
        ("mode", 6),
        ("confidence-label", 3),
        ("scale-bar", 1),
        ("legend", 1),
        ("colour-bar", 1),
    ] {
        assert_eq!(count(&svg, class), n, "class {class}");
    }
    assert!(svg.contains("Scenario tiny-0001"));
    assert_eq!(svg.matches("data-target=\"true\"").count(), 1);
    assert_eq!(
        svg.matches("data-static=\"true\"").count(),
        1,
        "the parked car"
    );
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
}

#[test]
fn synthetic_scene_counts_match_when_the_view_covers_everything() {
    let s = synth::generate_scenario(&synth::SynthConfig::default(), 3, 0).unwrap();
    let pts: Vec<(f64, f64)> = s
        .map_features
        .iter()
        .flat_map(|f| f.kind.points().iter().map(|p| (p.x, p.y)))
        .chain(s.tracks.iter().flat_map(|t| {
            t.states
                .iter()
                .filter(|x| x.valid)
                .map(|x| (x.center_x, x.center_y))
        }))
        .collect();
    let (x0, x1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
    let (y0, y1) = pts
        .iter()
        .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let opts = SceneRender {
        centre: Centre::Point {
            x: (x0 + x1) / 2.0,
            y: (y0 + y1) / 2.0,
        },
        radius: Radius::Metres((x1 - x0).max(y1 - y0) / 2.0 + 10.0),
        ..Default::default()
    };
    let svg = render_scene_svg(&s, None, &opts).unwrap();
    let of = |t: MapFeatureType| {
        s.map_features
            .iter()
            .filter(|f| f.kind.feature_type() == t)
            .count()
    };
    for (class, t) in [
        ("lane", MapFeatureType::Lane),
        ("road-line", MapFeatureType::RoadLine),
        ("road-edge", MapFeatureType::RoadEdge),
        ("crosswalk", MapFeatureType::Crosswalk),
        ("speed-bump", MapFeatureType::SpeedBump),
        ("driveway", MapFeatureType::Driveway),
        ("stop-sign", MapFeatureType::StopSign),
    ] {
        assert_eq!(count(&svg, class), of(t), "class {class}");
    }
    let observed = s
        .tracks
        .iter()
        .filter(|t| t.states[s.current_time_index].valid)
        .count();
    assert_eq!(count(&svg, "agent"), observed);
    assert_eq!(count(&svg, "past"), s.tracks_to_predict.len());
    assert_eq!(count(&svg, "mode"), 0, "no predictions given");
    assert_eq!(count(&svg, "colour-bar"), 0);
}

#[test]
fn a_smaller_view_leaves_out_features_far_away() {
    let s = common::tiny_scene();
    let opts = SceneRender {
        centre: Centre::Point { x: -50.0, y: 0.0 },
        radius: Radius::Metres(15.0),
        ..Default::default()
    };
    let svg = render_scene_svg(&s, None, &opts).unwrap();
    // The lanes reach the view; the crosswalk (x 20..24) and stop sign do not.
    assert_eq!(count(&svg, "lane"), 2);
    assert_eq!(count(&svg, "crosswalk"), 0);
    assert_eq!(count(&svg, "stop-sign"), 0);
}

#[test]
fn png_has_the_canvas_size_and_the_type_colours() {
    let s = common::tiny_scene();
    let opts = whole_tiny();
    let img = DecodedPng::decode(&render_scene_png(&s, None, &opts).unwrap()).unwrap();
    assert_eq!((img.width, img.height), opts.canvas_size());
    assert_eq!(opts.canvas_size(), (1300, 1060));
    assert!(
        img.distinct_colours() > 100,
        "a real picture, not a blank one"
    );
    let layout = opts.layout();
    // 10 px/m around the origin; a point at world (x, y):
    let at = |x: f64, y: f64| {
        img.pixel(
            (500.0 + 10.0 * x) as u32,
            (layout.map_y + 500.0 - 10.0 * y) as u32,
        )
    };
    let near = |a: [u8; 3], b: [u8; 3], tol: u8| (0..3).all(|c| a[c].abs_diff(b[c]) <= tol);
    // The target vehicle is at (-17, -2), heading east; its rear half is vehicle blue.
    assert!(
        near(at(-18.4, -2.5), [0x1f, 0x6f, 0xc5], 20),
        "{:?}",
        at(-18.4, -2.5)
    );
    // The parked car at (8, 7) is static: grey.
    assert!(
        near(at(8.5, 6.0), [0xa3, 0xa3, 0xa3], 20),
        "{:?}",
        at(8.5, 6.0)
    );
    // The cyclist at (26, 2) is green, the pedestrian at (22, -5.7) orange.
    assert!(
        near(at(26.3, 2.2), [0x2b, 0x9a, 0x3f], 30),
        "{:?}",
        at(26.3, 2.2)
    );
    // The map background far from everything.
    assert!(
        near(at(-45.0, 40.0), [0xf6, 0xf6, 0xf4], 2),
        "{:?}",
        at(-45.0, 40.0)
    );
    // Title text was drawn with the embedded font: dark pixels in the title band.
    let dark = (0..layout.map_y as u32)
        .flat_map(|y| (0..400).map(move |x| (x, y)))
        .filter(|&(x, y)| img.pixel(x, y).iter().all(|&c| c < 80))
        .count();
    assert!(dark > 200, "title text missing ({dark} dark pixels)");
}

#[test]
fn predictions_are_coloured_on_the_viridis_scale() {
    let s = common::tiny_scene();
    let p = common::fake_predictions(&s, 6, 5);
    let svg = render_scene_svg(&s, Some(&p), &whole_tiny()).unwrap();
    // The colour bar runs from viridis(0) to viridis(1).
    assert!(svg.contains("stop-color=\"#440154\"") && svg.contains("stop-color=\"#fde725\""));
    // The best mode's colour is on the scale at its confidence (0..ceil to a tenth).
    let best = p.groups[0]
        .modes
        .iter()
        .map(|m| m.confidence as f64)
        .fold(0.0, f64::max);
    let hi = (best * 10.0).ceil() / 10.0;
    let colour = render::color::viridis(best / hi).to_string();
    assert!(svg.contains(&format!("stroke=\"{colour}\"")), "{colour}");
}

fn degenerate_scene() -> Scenario {
    let mut s = common::tiny_scene();
    s.map_features.clear();
    // Zero-size boxes, a track that never moves, one that is never observed, one observed only now.
    for st in &mut s.tracks[1].states {
        st.length = 0.0;
        st.width = 0.0;
    }
    let still = s.tracks[2].states[0];
    for st in &mut s.tracks[2].states {
        *st = still;
    }
    for st in &mut s.tracks[3].states {
        st.valid = false;
    }
    for (i, st) in s.tracks[4].states.iter_mut().enumerate() {
        st.valid = i == s.current_time_index;
    }
    s
}

#[test]
fn scenes_without_map_predictions_or_motion_still_render() {
    let s = degenerate_scene();
    for opts in [
        SceneRender::default(),
        SceneRender {
            centre: Centre::Scene,
            ..Default::default()
        },
        SceneRender {
            targets: Targets::None,
            ..Default::default()
        },
        SceneRender {
            targets: Targets::Ids(vec![103]),
            ..Default::default()
        },
        SceneRender {
            legend: false,
            size_px: 200,
            ..Default::default()
        },
    ] {
        let svg = render_scene_svg(&s, None, &opts).unwrap();
        assert_eq!(count(&svg, "lane"), 0);
        assert_eq!(count(&svg, "mode"), 0);
        assert!(!svg.contains("NaN"), "{opts:?}");
        let img = DecodedPng::decode(&render_scene_png(&s, None, &opts).unwrap()).unwrap();
        assert_eq!((img.width, img.height), opts.canvas_size());
        assert!(img.distinct_colours() > 10);
    }
    // The never-observed track is not drawn; the others are.
    let svg = render_scene_svg(&s, None, &SceneRender::default()).unwrap();
    assert_eq!(count(&svg, "agent"), 4);
    // A scene with no track at all.
    let mut empty = s.clone();
    empty.tracks.clear();
    empty.tracks_to_predict.clear();
    empty.sdc_track_index = None;
    let svg = render_scene_svg(&empty, None, &SceneRender::default()).unwrap();
    assert_eq!(count(&svg, "agent"), 0);
}

#[test]
fn bad_input_is_an_error_naming_what_is_wrong() {
    let s = common::tiny_scene();
    let err = render_scene_svg(
        &s,
        None,
        &SceneRender {
            targets: Targets::Ids(vec![7]),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, RenderError::UnknownTrack { id: 7, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("100, 101"), "{err}");

    let mut p = common::fake_predictions(&s, 6, 5);
    p.scenario_id = "other".into();
    let err = render_scene_svg(&s, Some(&p), &SceneRender::default()).unwrap_err();
    assert!(
        err.to_string().contains("belongs to scenario other"),
        "{err}"
    );

    let mut p = common::fake_predictions(&s, 6, 5);
    p.groups[0].modes[2].agents[0].center_y[3] = f32::NAN;
    let err = render_scene_svg(&s, Some(&p), &SceneRender::default()).unwrap_err();
    assert!(
        err.to_string().contains("mode 2") && err.to_string().contains("point 3"),
        "{err}"
    );

    let mut bad = s.clone();
    bad.tracks[1].states[4].center_x = f64::INFINITY;
    let err = render_scene_svg(&bad, None, &SceneRender::default()).unwrap_err();
    assert!(matches!(err, RenderError::InvalidScene(_)), "{err}");
    assert!(err.to_string().contains("center_x"), "{err}");

    for opts in [
        SceneRender {
            size_px: 10,
            ..Default::default()
        },
        SceneRender {
            radius: Radius::Metres(-1.0),
            ..Default::default()
        },
        SceneRender {
            centre: Centre::Point {
                x: f64::NAN,
                y: 0.0,
            },
            ..Default::default()
        },
    ] {
        assert!(matches!(
            render_scene_svg(&s, None, &opts),
            Err(RenderError::InvalidOption { .. })
        ));
    }
}

#[test]
fn write_scene_picks_the_format_from_the_extension() {
    let s = common::tiny_scene();
    let dir = testdata::temp_dir("render-write");
    let opts = SceneRender {
        size_px: 300,
        ..Default::default()
    };
    render::write_scene(&dir.join("a.png"), &s, None, &opts).unwrap();
    render::write_scene(&dir.join("a.SVG"), &s, None, &opts).unwrap();
    assert!(
        std::fs::read(dir.join("a.png"))
            .unwrap()
            .starts_with(b"\x89PNG")
    );
    assert!(
        std::fs::read_to_string(dir.join("a.SVG"))
            .unwrap()
            .contains("<svg")
    );
    let err = render::write_scene(&dir.join("a.jpg"), &s, None, &opts).unwrap_err();
    assert!(matches!(err, RenderError::UnknownFormat { .. }), "{err}");
    assert!(!dir.join("a.jpg").exists());
}

#[test]
fn real_womd_and_av2_scenes_render() {
    let womd = testdata::require_shared!("data/womd/motion_data_one_scenario.tfrecord");
    let av2_dir = testdata::require_shared!("data/av2");
    let s = scene::womd::ScenarioReader::open(&womd)
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let p = common::fake_predictions(&s, 6, 5);
    let svg = render_scene_svg(&s, Some(&p), &SceneRender::default()).unwrap();
    assert!(count(&svg, "lane") > 20 && count(&svg, "road-edge") > 5);
    assert_eq!(count(&svg, "past"), s.tracks_to_predict.len());
    assert_eq!(count(&svg, "mode"), 6 * p.groups.len());
    let img = DecodedPng::decode(&render::raster::svg_to_png(&svg).unwrap()).unwrap();
    assert!(img.distinct_colours() > 200);

    let dir = av2::find_scenario_dirs(&[av2_dir]).unwrap().remove(0);
    let s = av2::read_scenario_dir(&dir).unwrap();
    let svg = render_scene_svg(
        &s,
        Some(&common::fake_predictions(&s, 6, 1)),
        &SceneRender::default(),
    )
    .unwrap();
    assert!(count(&svg, "drivable-area") > 0 && count(&svg, "lane") > 0);
    assert!(count(&svg, "agent") > 0);
}

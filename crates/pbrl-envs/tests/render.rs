//! Drawings of states (`pbrl_envs::render`): every drawable task's frame is finite, inside its
//! view where the task has a fixed one, and changes as the state does; bad input is an error.

use pbrl_envs::render::{DRAWN, Frame, Renderer, Shape};
use pbrl_envs::{Action, Space, make};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn points(f: &Frame) -> Vec<[f32; 2]> {
    f.shapes
        .iter()
        .flat_map(|s| match s {
            Shape::Poly { p, .. } | Shape::Line { p, .. } => p.clone(),
            Shape::Disc { p, .. } => vec![*p],
        })
        .collect()
}

#[test]
fn every_task_draws_its_states_and_the_drawing_moves_with_them() {
    for id in DRAWN {
        let mut env = make(id).unwrap();
        env.reset(Some(5));
        let mut r = Renderer::new(id, 5).unwrap();
        let first = r.frame(&env.state()).unwrap();
        let mut rng = StdRng::seed_from_u64(1);
        let space: Space = env.action_space().clone();
        for _ in 0..15 {
            let a: Action = space.sample(&mut rng);
            if env.step(&a).done() {
                break;
            }
        }
        let later = r.frame(&env.state()).unwrap();
        assert!(first.shapes.len() >= 2, "{id}: {:?}", first.shapes);
        for f in [&first, &later] {
            assert!(points(f).iter().flatten().all(|v| v.is_finite()), "{id}");
            let [x0, x1, y0, y1] = f.view;
            assert!(x0 < x1 && y0 < y1, "{id}: view {:?}", f.view);
        }
        assert_ne!(
            points(&first),
            points(&later),
            "{id}: the drawing did not move"
        );
        // The frame serialises for the page.
        let json = serde_json::to_string(&later).unwrap();
        let back: Frame = serde_json::from_str(&json).unwrap();
        assert_eq!(back.shapes.len(), later.shapes.len());
    }
}

#[test]
fn a_state_of_the_wrong_length_or_an_unknown_task_is_an_error() {
    let mut r = Renderer::new("CartPole-v1", 0).unwrap();
    let e = r.frame(&[0.0; 3]).unwrap_err().to_string();
    assert!(
        e.contains("CartPole-v1") && e.contains("3 values") && e.contains('4'),
        "{e}"
    );
    let e = Renderer::new("Pong-v5", 0).unwrap_err().to_string();
    assert!(e.contains("Pong-v5"), "{e}");
}

/// The flames' polygons: the shapes a drawing with the action has beyond the one without.
fn flames_of(r: &mut Renderer, state: &[f64], a: &Action) -> Vec<Shape> {
    let plain = r.frame(state).unwrap();
    let acting = r.frame_acting(state, Some(a)).unwrap();
    assert!(
        acting.shapes.ends_with(&plain.shapes),
        "the flames go under the drawing"
    );
    acting.shapes[..acting.shapes.len() - plain.shapes.len()].to_vec()
}

#[test]
fn lunar_lander_draws_the_engines_that_fire_below_and_beside_the_hull() {
    for (id, none, main, left, right) in [
        (
            "LunarLander-v3",
            Action::Discrete(0),
            Action::Discrete(2),
            Action::Discrete(1),
            Action::Discrete(3),
        ),
        (
            "LunarLanderContinuous-v3",
            Action::Continuous(vec![-1.0, 0.2]),
            Action::Continuous(vec![1.0, 0.0]),
            Action::Continuous(vec![-1.0, -1.0]),
            Action::Continuous(vec![-1.0, 1.0]),
        ),
    ] {
        let mut env = make(id).unwrap();
        env.reset(Some(3));
        let s = env.state();
        let (x, y) = (s[0] as f32, s[1] as f32);
        let mut r = Renderer::new(id, 3).unwrap();
        assert!(
            flames_of(&mut r, &s, &none).is_empty(),
            "{id}: no engine fires"
        );
        let main = flames_of(&mut r, &s, &main);
        assert_eq!(main.len(), 1, "{id}");
        let Shape::Poly { p, .. } = &main[0] else {
            panic!("{id}: {main:?}")
        };
        // The flame's tip is below the hull's centre (the hull starts nearly upright).
        assert!(p[1][1] < y - 0.5, "{id}: main flame {p:?} from ({x}, {y})");
        let tips: Vec<f32> = [left, right]
            .iter()
            .map(|a| {
                let f = flames_of(&mut r, &s, a);
                assert_eq!(f.len(), 1, "{id}: {a:?}");
                let Shape::Poly { p, .. } = &f[0] else {
                    panic!()
                };
                p[1][0] - x
            })
            .collect();
        // The two side engines blow to opposite sides.
        assert!(tips[0] * tips[1] < 0.0, "{id}: side flames' tips {tips:?}");
        // Outside the action space: drawn as no action.
        let bad = if id == "LunarLander-v3" {
            Action::Discrete(7)
        } else {
            Action::Continuous(vec![1.0])
        };
        assert!(flames_of(&mut r, &s, &bad).is_empty(), "{id}");
    }
}

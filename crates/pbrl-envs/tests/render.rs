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

//! The render session of a view: which picture is asked for and which is shown, in generations
//! (every change of the view starts one, and replies of an older one are dropped), previews
//! refined to the final picture, and the preview size adapted to the time previews take. Pure
//! logic: no window and no thread, so the transitions are unit-tested here.

use crate::worker::{adapt_divisor, Stage};

/// The state of the pictures of a view.
#[derive(Clone, Debug, PartialEq)]
pub struct Session {
    /// Increases with every change of the view; replies carry it back.
    generation: u64,
    /// The stage asked for in the current generation.
    asked: Stage,
    /// The stage shown of the current generation (`None`: nothing yet).
    shown: Option<Stage>,
    /// Window pixels per preview pixel.
    preview_divisor: u32,
    /// Whether a moving view shows previews first (the CPU backend).
    previews: bool,
}

/// A picture to ask the render thread for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ask {
    /// The generation it belongs to.
    pub generation: u64,
    /// Preview or final.
    pub stage: Stage,
    /// A preview's window pixels per preview pixel.
    pub preview_divisor: u32,
}

impl Session {
    /// A session that shows nothing yet; `previews` on the CPU backend.
    pub fn new(previews: bool) -> Session {
        Session {
            generation: 0,
            asked: Stage::Final,
            shown: None,
            preview_divisor: 4,
            previews,
        }
    }

    /// The view changed: a new generation, shown as a preview first where there are previews
    /// (not while `recording`, whose every frame is final).
    pub fn change(&mut self, recording: bool) -> Ask {
        let stage = if self.previews && !recording {
            Stage::Preview
        } else {
            Stage::Final
        };
        self.restart(stage)
    }

    /// A new generation asking for `stage` at once.
    pub fn restart(&mut self, stage: Stage) -> Ask {
        self.generation += 1;
        self.shown = None;
        self.ask(stage)
    }

    /// Asks for `stage` in the current generation.
    pub fn ask(&mut self, stage: Stage) -> Ask {
        self.asked = stage;
        Ask {
            generation: self.generation,
            stage,
            preview_divisor: self.preview_divisor,
        }
    }

    /// A picture of `generation` at `stage` arrived, traced in `trace_ms`: false (and ignored)
    /// when it belongs to an older generation.
    pub fn rendered(&mut self, generation: u64, stage: Stage, trace_ms: f64) -> bool {
        if generation != self.generation {
            return false;
        }
        self.shown = Some(stage);
        if stage == Stage::Preview {
            self.preview_divisor = adapt_divisor(self.preview_divisor, trace_ms);
        }
        true
    }

    /// The frame of `generation` failed to render: it counts as settled, and the view goes on
    /// from it. False when it belongs to an older generation.
    pub fn failed(&mut self, generation: u64) -> bool {
        if generation != self.generation {
            return false;
        }
        self.shown = Some(Stage::Final);
        true
    }

    /// The final picture of the current generation is shown, or a refinement of it (or its
    /// frame failed).
    pub fn settled(&self) -> bool {
        matches!(self.shown, Some(Stage::Final | Stage::Refine(_)))
    }

    /// The next refinement pass once the last one asked for is shown, for a view that
    /// accumulates samples while it is still (`None` while a picture is on its way).
    pub fn next_refinement(&self) -> Option<Stage> {
        match (self.shown, self.asked) {
            (Some(Stage::Final), Stage::Final) => Some(Stage::Refine(1)),
            (Some(Stage::Refine(shown)), Stage::Refine(asked)) if shown == asked => {
                Some(Stage::Refine(asked + 1))
            }
            _ => None,
        }
    }

    /// A preview is shown and the final picture not yet asked for: ask for it next.
    pub fn wants_final(&self) -> bool {
        self.shown == Some(Stage::Preview) && self.asked == Stage::Preview
    }

    /// The stage shown of the current generation.
    pub fn shown(&self) -> Option<Stage> {
        self.shown
    }
}

/// Folds a pass of `spp` samples per pixel into `mean`, the mean of `n` samples per pixel so
/// far (a running mean: no sum grows without bound).
pub fn add_pass(mean: &mut [glam::Vec3], n: &mut u32, pass: &[glam::Vec3], spp: u32) {
    let weight = spp as f32 / (*n + spp) as f32;
    for (m, p) in mean.iter_mut().zip(pass) {
        *m += (*p - *m) * weight;
    }
    *n += spp;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_fold_into_the_mean_of_all_their_samples() {
        use glam::Vec3;
        let passes = [[1.0, 2.0], [3.0, 0.0], [8.0, 4.0]];
        let (mut mean, mut n) = (
            vec![Vec3::splat(passes[0][0]), Vec3::splat(passes[0][1])],
            4,
        );
        for pass in &passes[1..] {
            let pixels = [Vec3::splat(pass[0]), Vec3::splat(pass[1])];
            add_pass(&mut mean, &mut n, &pixels, 4);
        }
        assert_eq!(n, 12);
        assert!(
            (mean[0].x - 4.0).abs() < 1e-6 && (mean[1].x - 2.0).abs() < 1e-6,
            "{mean:?}"
        );
    }

    #[test]
    fn a_change_shows_a_preview_then_the_final_picture() {
        let mut session = Session::new(true);
        let first = session.change(false);
        assert_eq!(first.stage, Stage::Preview);
        assert!(!session.settled() && !session.wants_final());
        assert!(session.rendered(first.generation, Stage::Preview, 40.0));
        assert!(session.wants_final());
        let last = session.ask(Stage::Final);
        assert_eq!(
            (last.generation, last.stage),
            (first.generation, Stage::Final)
        );
        assert!(!session.wants_final());
        assert!(session.rendered(last.generation, Stage::Final, 100.0));
        assert!(session.settled());
    }

    #[test]
    fn a_settled_view_refines_one_pass_at_a_time_until_it_changes() {
        let mut session = Session::new(false);
        let ask = session.change(false);
        assert_eq!(session.next_refinement(), None, "nothing shown yet");
        session.rendered(ask.generation, Stage::Final, 10.0);
        assert_eq!(session.next_refinement(), Some(Stage::Refine(1)));
        let refine = session.ask(Stage::Refine(1));
        assert_eq!(session.next_refinement(), None, "pass 1 is on its way");
        session.rendered(refine.generation, Stage::Refine(1), 10.0);
        assert!(session.settled());
        assert_eq!(session.next_refinement(), Some(Stage::Refine(2)));
        // A change starts over from the final picture.
        let moved = session.change(false);
        assert!(moved.generation > refine.generation);
        assert!(!session.rendered(refine.generation, Stage::Refine(2), 1.0));
        assert_eq!(session.next_refinement(), None);
    }

    #[test]
    fn replies_of_an_older_generation_are_dropped() {
        let mut session = Session::new(true);
        let old = session.change(false);
        let new = session.change(false);
        assert!(new.generation > old.generation);
        assert!(!session.rendered(old.generation, Stage::Final, 1.0));
        assert!(!session.failed(old.generation));
        assert_eq!(session.shown(), None);
        assert!(session.failed(new.generation), "a failed frame settles");
        assert!(session.settled());
    }

    #[test]
    fn without_previews_or_while_recording_every_picture_is_final() {
        let mut gpu = Session::new(false);
        assert_eq!(gpu.change(false).stage, Stage::Final);
        let mut cpu = Session::new(true);
        assert_eq!(cpu.change(true).stage, Stage::Final);
    }

    #[test]
    fn slow_previews_grow_coarser_and_quick_ones_finer() {
        let mut session = Session::new(true);
        let ask = session.change(false);
        assert_eq!(ask.preview_divisor, 4);
        session.rendered(ask.generation, Stage::Preview, 1000.0);
        assert_eq!(session.change(false).preview_divisor, 8);
        let ask = session.change(false);
        session.rendered(ask.generation, Stage::Preview, 1.0);
        assert_eq!(session.change(false).preview_divisor, 4);
        // A final picture's time does not change the previews.
        let ask = session.ask(Stage::Final);
        session.rendered(ask.generation, Stage::Final, 1000.0);
        assert_eq!(session.ask(Stage::Final).preview_divisor, 4);
    }
}

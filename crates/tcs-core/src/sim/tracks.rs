//! The channels' running state over a run: extremes, risks and slack
//! episodes, taken in segment by segment ([`Tracks::commit`]), and the
//! mission-ending risks that cut a step ([`Tracks::cutting_event`]).

use crate::events::{self, ch, locate, Feeds, Level, Levels, Piecewise, Segment, SlackTracker, NCH};
use crate::metrics::{Risk, Risks};
use crate::model::{Model, Observables, CABLES};
use crate::scenario::Scenario;

/// The cable of a tension or shortfall channel.
pub(super) fn cable_of(k: usize) -> Option<usize> {
    match k {
        ch::TETHER_T | ch::TETHER_SHORT => Some(0),
        _ if (ch::BRIDLE_T..ch::BRIDLE_T + 4).contains(&k) => Some(k - ch::BRIDLE_T + 1),
        _ if (ch::BRIDLE_SHORT..ch::BRIDLE_SHORT + 4).contains(&k) => Some(k - ch::BRIDLE_SHORT + 1),
        _ => None,
    }
}

/// Zero tension in cut cables.
pub(super) fn mask_cut(o: &mut Observables, cut: &[bool; CABLES]) {
    if cut[0] {
        o.tether_tension_n = 0.0;
    }
    for j in 0..4 {
        if cut[j + 1] {
            o.bridle_tension_n[j] = 0.0;
        }
    }
}

/// The risk levels of a run in channel units.
pub(super) fn levels(scenario: &Scenario, model: &Model) -> Levels {
    let th = &scenario.thresholds;
    let rupture = model.derived.rupture_load;
    let risk_level = |r: Risk| match r {
        Risk::Rupture => Level { value: rupture, inclusive: true },
        Risk::Collision => Level { value: -th.collision_distance_m, inclusive: false },
        Risk::Intertwist => Level { value: th.intertwist_deg, inclusive: false },
        Risk::AttitudeLoss => Level { value: th.attitude_loss_deg, inclusive: false },
        Risk::Spin => Level { value: th.spin_deg, inclusive: true },
        // Slack is decided by its episodes, not by a channel threshold.
        Risk::TetherSlack | Risk::BridleSlack => Level { value: f64::INFINITY, inclusive: false },
    };
    Levels::new(risk_level, th.slack_margin_m, th.slack_depth_m, th.slack_duration_s)
}

/// The running state of the channels: extremes, risks, slack episodes.
pub(super) struct Tracks {
    pub(super) lv: Levels,
    pub(super) best: [f64; NCH],
    pub(super) risks: Risks,
    pub(super) slack: [SlackTracker; CABLES],
    /// `after_rupture: "cut"`: a rupture cuts its cable instead of ending
    /// the run; every cable can break once.
    cut_on_rupture: bool,
    pub(super) cut: [bool; CABLES],
}

impl Tracks {
    pub(super) fn new(lv: Levels, v0: &[f64; NCH], cut_on_rupture: bool) -> Self {
        let mut t = Self {
            lv,
            best: *v0,
            risks: Risks::default(),
            slack: Default::default(),
            cut_on_rupture,
            cut: [false; CABLES],
        };
        // A risk already present at t = 0 (e.g. a start inside D_safe)
        // counts at 0; so does a cable already short at the start.
        for k in 0..NCH {
            match events::CHANNELS[k].feeds {
                Feeds::Risk(r) => {
                    if t.lv.risk[k].is_some_and(|l| l.passes(v0[k])) {
                        t.risks.set(r, Some(0.0));
                    }
                }
                Feeds::Slack(c) => {
                    if t.lv.episode.passes(v0[k]) {
                        t.slack[c].start_at(0.0, v0[k], &t.lv);
                    }
                }
                Feeds::Extreme => {}
            }
        }
        t
    }

    /// The level below which an interior maximum of channel k cannot
    /// matter, and the level above which an interior minimum cannot.
    fn triggers(&self, seg: &Segment, k: usize) -> (f64, Option<f64>) {
        match events::CHANNELS[k].feeds {
            Feeds::Slack(_) => {
                let ep = self.lv.episode;
                let inside = ep.passes(seg.va[k]) && ep.passes(seg.vb[k]);
                (self.best[k].min(ep.value), inside.then_some(ep.value))
            }
            _ => (self.best[k], None),
        }
    }

    fn piecewise(&self, seg: &Segment, k: usize, probe: &mut impl events::Probe) -> Piecewise {
        let (max_t, min_t) = self.triggers(seg, k);
        events::piecewise(seg, k, max_t, min_t, probe)
    }

    /// The first crossing of channel k's risk level on the segment, if the
    /// risk has not occurred yet (or `again`) and the channel passes it there.
    fn crossing(&self, k: usize, pw: &Piecewise, probe: &mut impl events::Probe, again: bool) -> Option<f64> {
        let Feeds::Risk(r) = events::CHANNELS[k].feeds else { return None };
        let level = self.lv.risk[k]?;
        if self.risks.get(r).is_some() && !again {
            return None;
        }
        let i = (0..pw.n).find(|&i| level.passes(pw.v[i]))?;
        if i == 0 {
            return Some(pw.t[0]);
        }
        Some(locate(k, level, (pw.t[i - 1], pw.v[i - 1]), (pw.t[i], pw.v[i]), true, probe))
    }

    /// The first crossing on the segment of a risk that cuts the step: a
    /// mission-ending one, or with `cut_on_rupture` a rupture of a cable
    /// not cut yet. Returns (time, risk, channel); the channels' pieces are
    /// kept for [`Tracks::commit`].
    pub(super) fn cutting_event(
        &self,
        seg: &Segment,
        probe: &mut impl events::Probe,
        cache: &mut [Option<Piecewise>; NCH],
    ) -> Option<(f64, Risk, usize)> {
        let mut first: Option<(f64, Risk, usize)> = None;
        for k in 0..NCH {
            let Feeds::Risk(r) = events::CHANNELS[k].feeds else { continue };
            let again = r == Risk::Rupture && self.cut_on_rupture;
            if !r.ends_mission() || (self.risks.get(r).is_some() && !again) {
                continue;
            }
            if again && cable_of(k).is_some_and(|c| self.cut[c]) {
                continue;
            }
            let pw = self.piecewise(seg, k, probe);
            cache[k] = Some(pw);
            if let Some(t) = self.crossing(k, &pw, probe, again) {
                if first.is_none_or(|f| t < f.0) {
                    first = Some((t, r, k));
                }
            }
        }
        first
    }

    /// Cuts cable c at t: its tension is zero from then on and its slack no
    /// longer means anything.
    pub(super) fn sever(&mut self, c: usize, t: f64) {
        self.cut[c] = true;
        self.slack[c].close(t, &self.lv);
    }

    /// Takes in the segment: extremes, risk crossings, slack episodes.
    pub(super) fn commit(&mut self, seg: &Segment, probe: &mut impl events::Probe, cache: &[Option<Piecewise>; NCH]) {
        let mut cand: [Option<f64>; Risk::COUNT] = [None; Risk::COUNT];
        for k in 0..NCH {
            let pw = cache[k].unwrap_or_else(|| self.piecewise(seg, k, probe));
            match events::CHANNELS[k].feeds {
                Feeds::Risk(r) => {
                    if let Some(t) = self.crossing(k, &pw, probe, false) {
                        let c = &mut cand[r.index()];
                        *c = Some(c.map_or(t, |x: f64| x.min(t)));
                    }
                }
                Feeds::Slack(c) if !self.cut[c] => self.slack[c].advance(k, &pw, &self.lv, probe),
                Feeds::Slack(_) => {}
                Feeds::Extreme => {}
            }
            // A cut cable's shortfall is no longer a slack.
            if !matches!(events::CHANNELS[k].feeds, Feeds::Slack(c) if self.cut[c]) {
                self.best[k] = self.best[k].max(pw.max());
            }
        }
        for r in Risk::ALL {
            if let Some(t) = cand[r.index()] {
                self.risks.set(r, Some(t));
            }
        }
        self.slack_risks();
    }

    fn slack_risks(&mut self) {
        let min_t = |s: &[SlackTracker]| s.iter().filter_map(|x| x.risk_t).reduce(f64::min);
        if let Some(t) = self.slack[0].risk_t {
            self.risks.set(Risk::TetherSlack, Some(t));
        }
        if let Some(t) = min_t(&self.slack[1..]) {
            self.risks.set(Risk::BridleSlack, Some(t));
        }
    }

    /// Closes open slack episodes at the end of the run.
    pub(super) fn finish(&mut self, t_end: f64) {
        for (c, s) in self.slack.iter_mut().enumerate() {
            s.close(t_end, &self.lv);
            let k = if c == 0 { ch::TETHER_SHORT } else { ch::BRIDLE_SHORT + c - 1 };
            s.summary.depth_max_m = self.best[k];
        }
        self.slack_risks();
    }
}

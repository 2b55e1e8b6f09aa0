//! Collision avoidance as velocity dampers (Faverjon & Tournassoud, "A local
//! based approach for path planning of manipulators with a high number of
//! degrees of freedom", ICRA 1987; in the form of Kanoun's thesis, 2009,
//! Sec. 3.3): for every pair of bodies at signed distance `d` (m),
//!
//! ```text
//! ḋ ≥ −ξ (d − d_s)/(d_i − d_s)     when d < d_i,     nothing when d ≥ d_i,
//! ```
//!
//! with `d_s` the minimum (safety) distance, `d_i` the influence distance and
//! `ξ` (m/s) the approach speed allowed at the edge of the influence zone.
//! The pair can approach at most exponentially and never closer than `d_s`.
//!
//! Each row's value is `γ = min(d, d_i)`, held `γ ≥ d_s`
//! ([`Relation::AtLeast`]) with gain `k = ξ/(d_i − d_s)` and margin 0 (the
//! task's [`Damper::rule`]): the rule of Sec. IV-D then writes
//! `∂γ/∂x ẋ ≥ −k(γ − d_s)`, which is the damper inside `d_i`, and outside
//! (`γ = d_i`, `∂γ/∂x = 0`) the row `0 ≥ −ξ` that every velocity satisfies:
//! an inactive row, so the task's dimension stays fixed. (A margin `m`
//! shifts the safety distance to `d_s + m`; it must stay below `d_i − d_s`.)
//!
//! `∂d/∂x = nᵀ (J_pa − J_pb)` from the witness points' Jacobians
//! ([`qpstack_core::collision::distance_gradient`]). A broad phase skips the
//! exact distance of a pair whose bounding spheres are `d_i` or more apart.

use nalgebra::{DMatrix, DVector, Matrix6xX, Vector3};
use qpstack_core::collision::{distance, Body, Proximity};
use qpstack_core::constraint::{ConstraintRule, Relation, RuleError};
use qpstack_core::spatial::Pose;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::tree::{KinematicTree, LinkId};
use qpstack_core::world::{Frame, PlaceId, World};
use std::cell::RefCell;

/// The velocity damper's parameters, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damper {
    min_distance: f64,
    influence_distance: f64,
    approach_speed: f64,
}

impl Damper {
    /// `d_s = min_distance ≥ 0` (m), `d_i = influence_distance > d_s` (m) and
    /// `ξ = approach_speed > 0` (m/s), all finite.
    pub fn new(
        min_distance: f64,
        influence_distance: f64,
        approach_speed: f64,
    ) -> Result<Self, TaskError> {
        if !(min_distance.is_finite() && min_distance >= 0.0) {
            return Err(TaskError::Invalid(format!(
                "`min_distance` must be a finite number ≥ 0, got {min_distance}"
            )));
        }
        if !(influence_distance.is_finite() && influence_distance > min_distance) {
            return Err(TaskError::Invalid(format!(
                "`influence_distance` must be finite and > `min_distance` ({min_distance}), got {influence_distance}"
            )));
        }
        if !(approach_speed.is_finite() && approach_speed > 0.0) {
            return Err(TaskError::Invalid(format!(
                "the approach speed ξ must be a finite number > 0, got {approach_speed}"
            )));
        }
        Ok(Self {
            min_distance,
            influence_distance,
            approach_speed,
        })
    }

    /// `d_s` (m).
    pub fn min_distance(&self) -> f64 {
        self.min_distance
    }

    /// `d_i` (m).
    pub fn influence_distance(&self) -> f64 {
        self.influence_distance
    }

    /// `ξ` (m/s).
    pub fn approach_speed(&self) -> f64 {
        self.approach_speed
    }

    /// The gain `k = ξ/(d_i − d_s)` (1/s) that makes the rule the damper.
    pub fn gain(&self) -> f64 {
        self.approach_speed / (self.influence_distance - self.min_distance)
    }

    /// The constraint rule that holds the task as the damper: `≥`, gain
    /// [`gain`](Self::gain), margin 0, hard without a slack weight.
    pub fn rule(&self, slack_weight: Option<f64>) -> Result<ConstraintRule, RuleError> {
        ConstraintRule::new(Relation::AtLeast, self.gain(), 0.0, slack_weight)
    }
}

/// Bodies, the pairs watched, and each body's bounding sphere in its link's
/// coordinates (the broad phase).
#[derive(Debug, Clone, PartialEq)]
struct Pairs {
    bodies: Vec<Body>,
    /// Per body, the world's place it moves with (its `offset` then in the
    /// place's frame), if any.
    places: Vec<Option<PlaceId>>,
    spheres: Vec<(Vector3<f64>, f64)>,
    pairs: Vec<(usize, usize)>,
    damper: Damper,
    links: LinkJacobians,
}

/// Each link's origin and world Jacobian for one gradient evaluation, kept
/// from tick to tick so a steady-state gradient allocates nothing (the
/// [`Task`] methods take `&self`, hence the `RefCell`). Scratch only: no part
/// of the task's equality or its clone.
#[derive(Debug, Default)]
struct LinkJacobians(RefCell<Vec<LinkJacobian>>);

/// A link, its origin in the world and its world Jacobian.
type LinkJacobian = (LinkId, Vector3<f64>, Matrix6xX<f64>);

impl Clone for LinkJacobians {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl PartialEq for LinkJacobians {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Pairs {
    fn new(
        tree: &KinematicTree,
        bodies: Vec<Body>,
        pairs: Vec<(usize, usize)>,
        damper: Damper,
    ) -> Result<Self, TaskError> {
        for (k, b) in bodies.iter().enumerate() {
            // Re-validated: a `Body` has public fields.
            Body::new(tree, b.link, b.offset, b.shape)
                .map_err(|e| TaskError::Invalid(format!("collision body {k}: {e}")))?;
        }
        for &(i, j) in &pairs {
            if i >= bodies.len() || j >= bodies.len() {
                return Err(TaskError::Invalid(format!(
                    "pair ({i}, {j}) names a body beyond the {} given",
                    bodies.len()
                )));
            }
            if bodies[i].link == bodies[j].link {
                return Err(TaskError::Invalid(format!(
                    "pair ({i}, {j}): both bodies are on link `{}`, their distance never changes",
                    tree.link_name(bodies[i].link)
                )));
            }
        }
        let spheres = bodies
            .iter()
            .map(|b| {
                let (c, r) = b.shape.bounding_sphere();
                (b.offset.transform_point(&c), r)
            })
            .collect();
        Ok(Self {
            places: vec![None; bodies.len()],
            bodies,
            spheres,
            pairs,
            damper,
            links: LinkJacobians::default(),
        })
    }

    /// The world pose of the frame body `k`'s offset is given in: its
    /// place's, else its link's.
    fn base(&self, world: &World, k: usize) -> Pose {
        // A place id was checked against the world when it was given.
        match self.places[k].and_then(|id| world.places().get(id.0)) {
            Some(place) => place.pose,
            None => world
                .state
                .relative_pose(world.state.tree().root(), self.bodies[k].link),
        }
    }

    /// Body `k`'s proximity to body `l` at the world's current state.
    fn proximity(&self, world: &World, k: usize, l: usize) -> Proximity {
        let (a, b) = (&self.bodies[k], &self.bodies[l]);
        let pose = |k: usize, body: &Body| self.base(world, k) * body.offset;
        distance(&a.shape, &pose(k, a), &b.shape, &pose(l, b))
    }

    /// The pair's exact proximity, or `None` when the broad phase shows
    /// `d ≥ d_i`: `‖c_a − c_b‖ − R_a − R_b ≥ d_i` for the bounding spheres.
    fn near(&self, world: &World, pair: usize) -> Option<(&Body, &Body, Proximity)> {
        let (i, j) = self.pairs[pair];
        let (a, b) = (&self.bodies[i], &self.bodies[j]);
        let centre = |k: usize| self.base(world, k).transform_point(&self.spheres[k].0);
        let apart = (centre(i) - centre(j)).norm() - self.spheres[i].1 - self.spheres[j].1;
        if apart >= self.damper.influence_distance {
            return None;
        }
        let p = self.proximity(world, i, j);
        (p.distance < self.damper.influence_distance).then_some((a, b, p))
    }

    /// `∂γ/∂t`: row `k` is `nᵀ(v_a(p_a) − v_b(p_b))` for the velocities of
    /// the witness points on bodies that move with a place (`v + ω × r`),
    /// zero for a far pair.
    fn time_derivative(&self, world: &World, out: &mut DVector<f64>) {
        for k in 0..self.pairs.len() {
            let (i, j) = self.pairs[k];
            let moving = self.places[i].is_some() || self.places[j].is_some();
            out[k] = match self.near(world, k) {
                Some((_, _, p)) if moving => self.moved(world, k, &p),
                _ => 0.0,
            };
        }
    }

    /// Pair `k`'s `∂d/∂t` at proximity `p`: `nᵀ(v_a(p_a) − v_b(p_b))`.
    fn moved(&self, world: &World, k: usize, p: &Proximity) -> f64 {
        let (i, j) = self.pairs[k];
        let mut rate = 0.0;
        for (body, point, sign) in [(i, p.point_a, 1.0), (j, p.point_b, -1.0)] {
            if let Some(place) = self.places[body].and_then(|id| world.places().get(id.0)) {
                let v = place.twist.fixed_rows::<3>(0);
                let w = place.twist.fixed_rows::<3>(3);
                let at = v + w.cross(&(point - place.pose.translation));
                rate += sign * p.normal.dot(&at);
            }
        }
        rate
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) {
        for k in 0..self.pairs.len() {
            out[k] = match self.near(ctx.world, k) {
                Some((_, _, p)) => p.distance,
                None => self.damper.influence_distance,
            };
        }
    }

    /// Row `k` is `nᵀ(J_pa − J_pb)` ([`qpstack_core::collision::distance_gradient`]), with each
    /// link's Jacobian computed once for all its pairs and moved to the
    /// witness point: `nᵀ J_p = nᵀ J_v − (n × (p − o))ᵀ J_ω`, `o` the link's origin.
    /// With `value`, the rows' values too, from the same proximities.
    fn gradient(
        &self,
        ctx: &Context,
        mut value: Option<&mut DVector<f64>>,
        mut time_derivative: Option<&mut DVector<f64>>,
        out: &mut DMatrix<f64>,
    ) -> Result<(), TaskError> {
        let world = ctx.world;
        let root = world.state.tree().root();
        let mut links = self.links.0.borrow_mut();
        if links.is_empty() {
            // Room for every body's link at once: later ticks allocate nothing
            // whichever pairs come near.
            for body in self.bodies.iter().filter(|b| b.link != root) {
                if !links.iter().any(|(l, _, _)| *l == body.link) {
                    links.push((body.link, Vector3::zeros(), Matrix6xX::zeros(world.width())));
                }
            }
        }
        let mut used = 0;
        for k in 0..self.pairs.len() {
            let near = self.near(world, k);
            if let Some(value) = value.as_deref_mut() {
                value[k] = near
                    .as_ref()
                    .map_or(self.damper.influence_distance, |(_, _, p)| p.distance);
            }
            if let Some(dt) = time_derivative.as_deref_mut() {
                dt[k] = near
                    .as_ref()
                    .map_or(0.0, |(_, _, p)| self.moved(world, k, p));
            }
            let Some((a, b, p)) = near else {
                continue;
            };
            for (body, point, sign) in [(a, p.point_a, 1.0), (b, p.point_b, -1.0)] {
                if body.link == root {
                    continue;
                }
                let at = match links[..used].iter().position(|(l, _, _)| *l == body.link) {
                    Some(at) => at,
                    None => {
                        if used == links.len() {
                            links.push((body.link, Vector3::zeros(), Matrix6xX::zeros(0)));
                        }
                        let (l, origin, j) = &mut links[used];
                        *l = body.link;
                        *origin = world.state.relative_pose(root, body.link).translation;
                        world.jacobian_into(&Frame::link(body.link), root, j)?;
                        used += 1;
                        used - 1
                    }
                };
                let (_, origin, j) = &links[at];
                let lever = p.normal.cross(&(point - origin));
                for c in 0..j.ncols() {
                    let v = p.normal.dot(&j.fixed_view::<3, 1>(0, c))
                        - lever.dot(&j.fixed_view::<3, 1>(3, c));
                    out[(k, c)] += sign * v;
                }
            }
        }
        Ok(())
    }

    fn proximities(&self, world: &World) -> Vec<Proximity> {
        self.pairs
            .iter()
            .map(|&(i, j)| self.proximity(world, i, j))
            .collect()
    }
}

/// Whether the bodies on links `a` and `b` are adjacent: on the same link,
/// on links no moving joint separates, or one's link the nearest
/// body-carrying ancestor of the other's (parent and child once links
/// without bodies — the PR2's roll and flex frames — are skipped).
fn adjacent(tree: &KinematicTree, carrying: &[LinkId], a: LinkId, b: LinkId) -> bool {
    let links = tree.links();
    if a == b || links[a.0].last_moving == links[b.0].last_moving {
        return true;
    }
    let body_parent = |l: LinkId| {
        let mut at = l;
        while let Some(j) = links[at.0].parent_joint {
            at = tree.joints()[j].parent;
            if carrying.contains(&at) {
                return Some(at);
            }
        }
        None
    };
    body_parent(a) == Some(b) || body_parent(b) == Some(a)
}

/// Self-collision avoidance: one damper row (see the module documentation)
/// per pair of the robot's bodies.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfCollision {
    pairs: Pairs,
}

impl SelfCollision {
    /// Every pair of `bodies` that is not adjacent (see [`SelfCollision::default_pairs`]).
    pub fn new(tree: &KinematicTree, bodies: Vec<Body>, damper: Damper) -> Result<Self, TaskError> {
        let pairs = Self::default_pairs(tree, &bodies);
        Self::with_pairs(tree, bodies, &pairs, damper)
    }

    /// Only the pairs `(i, j)` of indices into `bodies` (the allow-list);
    /// a pair of bodies on one link is an error.
    pub fn with_pairs(
        tree: &KinematicTree,
        bodies: Vec<Body>,
        pairs: &[(usize, usize)],
        damper: Damper,
    ) -> Result<Self, TaskError> {
        Ok(Self {
            pairs: Pairs::new(tree, bodies, pairs.to_vec(), damper)?,
        })
    }

    /// The pairs `(i, j)`, `i < j`, of bodies that are not adjacent: not on
    /// the same link or on links no moving joint separates, and neither's
    /// link the nearest body-carrying ancestor of the other's.
    pub fn default_pairs(tree: &KinematicTree, bodies: &[Body]) -> Vec<(usize, usize)> {
        let carrying: Vec<LinkId> = bodies.iter().map(|b| b.link).collect();
        let mut pairs = Vec::new();
        for i in 0..bodies.len() {
            for j in i + 1..bodies.len() {
                if !adjacent(tree, &carrying, bodies[i].link, bodies[j].link) {
                    pairs.push((i, j));
                }
            }
        }
        pairs
    }

    /// The bodies.
    pub fn bodies(&self) -> &[Body] {
        &self.pairs.bodies
    }

    /// The pairs, one per row.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs.pairs
    }

    /// The damper.
    pub fn damper(&self) -> &Damper {
        &self.pairs.damper
    }

    /// Every pair's exact proximity (no broad phase, no clipping at `d_i`), in row order.
    pub fn proximities(&self, world: &World) -> Vec<Proximity> {
        self.pairs.proximities(world)
    }
}

/// Both tasks are their pairs' damper rows, held `≥ d_s`.
macro_rules! damper_task {
    ($task:ty) => {
        impl Task for $task {
            fn dim(&self) -> usize {
                self.pairs.pairs.len()
            }

            fn relation(&self) -> Relation {
                Relation::AtLeast
            }

            fn desired(&self, out: &mut DVector<f64>) {
                out.fill(self.pairs.damper.min_distance);
            }

            fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
                self.pairs.value(ctx, out);
                Ok(())
            }

            fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
                self.pairs.gradient(ctx, None, None, out)
            }

            fn time_derivative(
                &self,
                ctx: &Context,
                out: &mut DVector<f64>,
            ) -> Result<(), TaskError> {
                self.pairs.time_derivative(ctx.world, out);
                Ok(())
            }

            /// Value and gradient from one proximity per pair, and `∂γ/∂t`
            /// from the places' twists.
            fn evaluate(
                &self,
                ctx: &Context,
                value: &mut DVector<f64>,
                gradient: &mut DMatrix<f64>,
                time_derivative: &mut DVector<f64>,
            ) -> Result<(), TaskError> {
                self.pairs
                    .gradient(ctx, Some(value), Some(time_derivative), gradient)
            }
        }
    };
}

damper_task!(SelfCollision);

/// Collision avoidance between the robot's bodies and bodies fixed in the
/// world: one damper row (see the module documentation) per pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    pairs: Pairs,
    robot: usize,
}

impl Collision {
    /// Every robot body against every world body (each on the tree's root:
    /// [`Body::fixed`]).
    pub fn new(
        tree: &KinematicTree,
        robot: Vec<Body>,
        with: Vec<Body>,
        damper: Damper,
    ) -> Result<Self, TaskError> {
        let pairs: Vec<(usize, usize)> = (0..robot.len())
            .flat_map(|i| (0..with.len()).map(move |j| (i, j)))
            .collect();
        Self::with_pairs(tree, robot, with, &pairs, damper)
    }

    /// Only the pairs `(robot body, world body)` listed (indices into `robot` and `with`).
    pub fn with_pairs(
        tree: &KinematicTree,
        robot: Vec<Body>,
        with: Vec<Body>,
        pairs: &[(usize, usize)],
        damper: Damper,
    ) -> Result<Self, TaskError> {
        if let Some(k) = with.iter().position(|b| b.link != tree.root()) {
            return Err(TaskError::Invalid(format!(
                "world body {k} is on link `{}`, not fixed in the world (`{}`)",
                tree.link_name(with[k].link),
                tree.link_name(tree.root())
            )));
        }
        if let Some(k) = robot.iter().position(|b| b.link == tree.root()) {
            return Err(TaskError::Invalid(format!(
                "robot body {k} is on the root `{}`: give it as a world body",
                tree.link_name(tree.root())
            )));
        }
        let n = robot.len();
        if let Some(&(i, j)) = pairs.iter().find(|&&(i, j)| i >= n || j >= with.len()) {
            return Err(TaskError::Invalid(format!(
                "pair ({i}, {j}) names a body beyond the {n} robot and {} world bodies given",
                with.len()
            )));
        }
        let pairs: Vec<(usize, usize)> = pairs.iter().map(|&(i, j)| (i, n + j)).collect();
        let mut bodies = robot;
        bodies.extend(with);
        Ok(Self {
            pairs: Pairs::new(tree, bodies, pairs, damper)?,
            robot: n,
        })
    }

    /// The same task with world body `k` moving with place `places[k]`
    /// of `world` (its pose then in the place's frame), where given: its
    /// twist is fed forward as `∂γ/∂t`.
    pub fn with_places(
        mut self,
        world: &World,
        places: &[Option<PlaceId>],
    ) -> Result<Self, TaskError> {
        let n = self.world_bodies().len();
        if places.len() != n {
            return Err(TaskError::Invalid(format!(
                "{} places for {n} world bodies",
                places.len()
            )));
        }
        if let Some(id) = places
            .iter()
            .flatten()
            .find(|id| id.0 >= world.places().len())
        {
            return Err(TaskError::Invalid(format!(
                "place #{} is not one of the world's {}",
                id.0,
                world.places().len()
            )));
        }
        self.pairs.places[self.robot..].copy_from_slice(places);
        Ok(self)
    }

    /// The robot's bodies.
    pub fn robot_bodies(&self) -> &[Body] {
        &self.pairs.bodies[..self.robot]
    }

    /// The world bodies.
    pub fn world_bodies(&self) -> &[Body] {
        &self.pairs.bodies[self.robot..]
    }

    /// The pairs `(robot body, world body)`, one per row.
    pub fn pairs(&self) -> Vec<(usize, usize)> {
        self.pairs
            .pairs
            .iter()
            .map(|&(i, j)| (i, j - self.robot))
            .collect()
    }

    /// The damper.
    pub fn damper(&self) -> &Damper {
        &self.pairs.damper
    }

    /// Every pair's exact proximity (robot body as `a`), in row order.
    pub fn proximities(&self, world: &World) -> Vec<Proximity> {
        self.pairs.proximities(world)
    }
}

damper_task!(Collision);

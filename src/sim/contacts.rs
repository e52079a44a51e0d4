//! A query dispatcher that repairs contacts parry's manifold search lost.
//!
//! In a settling pile of bobbins, parry 0.31's manifolds for some pairs of thin parts (6 mm
//! flanges, faceted tubes) say "apart" (or hold no point) while the shapes interpenetrate by
//! 2–5 mm: the manifold is reused while the pair turns less than 1° and slides less than 1 mm
//! (`ContactManifold::try_update_contacts_eps`), and the polygonal-feature search can come back
//! empty when its GJK reports an intersection it cannot resolve. The plain `contact` query
//! still finds the penetration. So after the default manifold computation, a convex pair whose
//! manifold has no penetrating point is checked with `contact`; a penetration deeper than
//! 0.3 mm found there replaces the manifold by that one contact point. Forcing a full manifold recomputation every
//! step instead made piles jitter and never settle.

use rapier3d::geometry::{ContactData, ContactManifoldData};
use rapier3d::math::{Pose, Real, Vector};
use rapier3d::parry::query::details::{NormalConstraints, ShapeCastOptions};
use rapier3d::parry::query::{
    ClosestPoints, Contact, ContactManifold, ContactManifoldsWorkspace, DefaultQueryDispatcher,
    NonlinearRigidMotion, PersistentQueryDispatcher, QueryDispatcher, ShapeCastHit, ShapeDistance,
    ShapeIntersection, TrackedContact, Unsupported,
};
use rapier3d::parry::shape::{PackedFeatureId, Shape};

/// Penetrations shallower than this (m) are left alone: for shapes that merely touch, parry's
/// `contact` can report a micrometre penetration with the normal flipped, and a repaired contact
/// with a flipped normal glues the shapes together. The lost contacts this is for are 1–5 mm.
const REPAIR_DEPTH: f32 = 3e-4;

pub(crate) struct ContactRepairDispatcher;

impl QueryDispatcher for ContactRepairDispatcher {
    fn intersection_test(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
    ) -> Result<ShapeIntersection, Unsupported> {
        DefaultQueryDispatcher.intersection_test(pos12, g1, g2)
    }

    fn distance(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
    ) -> Result<ShapeDistance, Unsupported> {
        DefaultQueryDispatcher.distance(pos12, g1, g2)
    }

    fn contact(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
    ) -> Result<Option<Contact>, Unsupported> {
        DefaultQueryDispatcher.contact(pos12, g1, g2, prediction)
    }

    fn closest_points(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        max_dist: Real,
    ) -> Result<ClosestPoints, Unsupported> {
        DefaultQueryDispatcher.closest_points(pos12, g1, g2, max_dist)
    }

    fn cast_shapes(
        &self,
        pos12: &Pose,
        local_vel12: Vector,
        g1: &dyn Shape,
        g2: &dyn Shape,
        options: ShapeCastOptions,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        DefaultQueryDispatcher.cast_shapes(pos12, local_vel12, g1, g2, options)
    }

    fn cast_shapes_nonlinear(
        &self,
        motion1: &NonlinearRigidMotion,
        g1: &dyn Shape,
        motion2: &NonlinearRigidMotion,
        g2: &dyn Shape,
        start_time: Real,
        end_time: Real,
        stop_at_penetration: bool,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        DefaultQueryDispatcher.cast_shapes_nonlinear(
            motion1,
            g1,
            motion2,
            g2,
            start_time,
            end_time,
            stop_at_penetration,
        )
    }
}

impl PersistentQueryDispatcher<ContactManifoldData, ContactData> for ContactRepairDispatcher {
    fn contact_manifolds(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
        manifolds: &mut Vec<ContactManifold<ContactManifoldData, ContactData>>,
        workspace: &mut Option<ContactManifoldsWorkspace>,
    ) -> Result<(), Unsupported> {
        PersistentQueryDispatcher::contact_manifolds(
            &DefaultQueryDispatcher,
            pos12,
            g1,
            g2,
            prediction,
            manifolds,
            workspace,
        )?;
        if g1.is_convex() && g2.is_convex() {
            let penetrating = manifolds
                .iter()
                .any(|m| m.points.iter().any(|p| p.dist < 0.0));
            if !penetrating {
                if let Ok(Some(c)) = DefaultQueryDispatcher.contact(pos12, g1, g2, 0.0) {
                    if c.dist < -REPAIR_DEPTH {
                        if manifolds.is_empty() {
                            manifolds.push(ContactManifold::with_data(
                                0,
                                0,
                                ContactManifoldData::default(),
                            ));
                        }
                        manifolds.truncate(1);
                        let m = &mut manifolds[0];
                        m.points.clear();
                        m.points.push(TrackedContact::new(
                            c.point1,
                            c.point2,
                            PackedFeatureId::UNKNOWN,
                            PackedFeatureId::UNKNOWN,
                            c.dist,
                        ));
                        m.local_n1 = c.normal1;
                        m.local_n2 = c.normal2;
                    }
                }
            }
        }
        Ok(())
    }

    fn contact_manifold_convex_convex(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        normal_constraints1: Option<&dyn NormalConstraints>,
        normal_constraints2: Option<&dyn NormalConstraints>,
        prediction: Real,
        manifold: &mut ContactManifold<ContactManifoldData, ContactData>,
    ) -> Result<(), Unsupported> {
        DefaultQueryDispatcher.contact_manifold_convex_convex(
            pos12,
            g1,
            g2,
            normal_constraints1,
            normal_constraints2,
            prediction,
            manifold,
        )
    }
}

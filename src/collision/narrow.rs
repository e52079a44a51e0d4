//! Internal: compiled parts, cheap lower bounds and exact (parry) distances.
//!
//! A [`Part`] is one primitive rigidly attached to a frame (the world, a joint frame, the TCP).
//! Lower bounds come from a few covering spheres per part; the exact distance from parry, with
//! an analytic segment–segment path for sphere/capsule pairs (the arm's capsules).

use super::shapes::Primitive;
use super::CollisionError;
use crate::model::Rt;
use nalgebra::{Matrix3, Vector3};
use parry3d_f64::math::{Matrix as PMat, Pose as PPose, Rotation as PRot, Vector as PVec};
use parry3d_f64::query::{ClosestPoints, DefaultQueryDispatcher, QueryDispatcher};
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Segment, Shape};

pub(crate) type V3 = Vector3<f64>;

#[inline]
pub(crate) fn pvec(v: &V3) -> PVec {
    PVec::new(v.x, v.y, v.z)
}

#[inline]
pub(crate) fn nvec(v: PVec) -> V3 {
    V3::new(v.x, v.y, v.z)
}

#[inline]
pub(crate) fn ppose(rt: &Rt) -> PPose {
    let r = &rt.r;
    let m = PMat::from_cols(
        PVec::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        PVec::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        PVec::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    PPose::from_parts(pvec(&rt.t), PRot::from_mat3(&m))
}

#[inline]
pub(crate) fn apply(a: &Rt, p: &V3) -> V3 {
    a.r * p + a.t
}

/// `a^-1 * b`.
#[inline]
pub(crate) fn inv_mul(a: &Rt, b: &Rt) -> Rt {
    let rt = a.r.transpose();
    Rt {
        r: rt * b.r,
        t: rt * (b.t - a.t),
    }
}

/// Rotation taking parry's cylinder axis (y) onto ours (z): Rx(+pi/2).
fn y_to_z() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
}

#[derive(Debug, Clone)]
pub(crate) enum Geom {
    Ball(Ball),
    Cuboid(Cuboid),
    /// The capsule, and its core segment (used with the radius subtracted).
    Capsule(Capsule, Segment),
    Cylinder(Cylinder),
}

impl Geom {
    pub(crate) fn shape(&self) -> &dyn Shape {
        match self {
            Geom::Ball(s) => s,
            Geom::Cuboid(s) => s,
            Geom::Capsule(s, _) => s,
            Geom::Cylinder(s) => s,
        }
    }

    /// The shape GJK works on and the radius to subtract: capsules as segments.
    fn core(&self) -> (&dyn Shape, f64) {
        match self {
            Geom::Capsule(c, s) => (s, c.radius),
            other => (other.shape(), 0.0),
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct Part {
    pub name: String,
    pub primitive: Primitive,
    /// Pose of the primitive (our convention, axis z) in the frame it is attached to.
    pub frame_T_part: Rt,
    /// Pose of the parry shape in that frame (parry's cylinders stand along y).
    pub frame_T_geom: Rt,
    pub geom: Geom,
    /// Spheres and capsules: core segment end points in the frame, and the radius.
    pub round: Option<(V3, V3, f64)>,
    /// Bounding sphere in the frame.
    pub center: V3,
    pub radius: f64,
    /// Covering spheres (centre in the frame, radius): their union contains the part.
    pub cover: Vec<(V3, f64)>,
}

impl Part {
    pub(crate) fn new(
        name: &str,
        primitive: Primitive,
        frame_T_part: Rt,
    ) -> Result<Part, CollisionError> {
        primitive.validate(name)?;
        if !(frame_T_part.r.iter().all(|v| v.is_finite())
            && frame_T_part.t.iter().all(|v| v.is_finite()))
        {
            return Err(CollisionError::PoseNotFinite {
                what: name.to_string(),
            });
        }
        let mut frame_T_geom = frame_T_part;
        let z = |h: f64| frame_T_part.r * V3::new(0.0, 0.0, h) + frame_T_part.t;
        let mut round = None;
        let (geom, radius, local_cover): (Geom, f64, Vec<(V3, f64)>) = match primitive {
            Primitive::Sphere { radius } => {
                round = Some((frame_T_part.t, frame_T_part.t, radius));
                (
                    Geom::Ball(Ball::new(radius)),
                    radius,
                    vec![(V3::zeros(), radius)],
                )
            }
            Primitive::Capsule { radius, length } => {
                let h = 0.5 * length;
                round = Some((z(-h), z(h), radius));
                let a = PVec::new(0.0, 0.0, -h);
                let b = PVec::new(0.0, 0.0, h);
                let n = ((length / radius).ceil() as usize).clamp(1, 16);
                let s = length / n as f64;
                let r = (radius * radius + 0.25 * s * s).sqrt();
                let cover = (0..=n)
                    .map(|k| (V3::new(0.0, 0.0, -h + k as f64 * s), r))
                    .collect();
                (
                    Geom::Capsule(Capsule::new(a, b, radius), Segment::new(a, b)),
                    h + radius,
                    cover,
                )
            }
            Primitive::Box { size } => {
                let he = 0.5 * V3::new(size[0], size[1], size[2]);
                (
                    Geom::Cuboid(Cuboid::new(pvec(&he))),
                    he.norm(),
                    box_cover(&he),
                )
            }
            Primitive::Cylinder { radius, length } => {
                frame_T_geom.r = frame_T_part.r * y_to_z();
                let h = 0.5 * length;
                let cover = if h > radius {
                    let n = ((h / radius).ceil() as usize).clamp(1, 16);
                    let s = length / n as f64;
                    let r = (radius * radius + 0.25 * s * s).sqrt();
                    (0..n)
                        .map(|k| (V3::new(0.0, 0.0, -h + (k as f64 + 0.5) * s), r))
                        .collect()
                } else {
                    vec![(V3::zeros(), (radius * radius + h * h).sqrt())]
                };
                (
                    Geom::Cylinder(Cylinder::new(h, radius)),
                    (radius * radius + h * h).sqrt(),
                    cover,
                )
            }
        };
        let cover = local_cover
            .into_iter()
            .map(|(c, r)| (apply(&frame_T_part, &c), r))
            .collect();
        Ok(Part {
            name: name.to_string(),
            primitive,
            frame_T_part,
            frame_T_geom,
            geom,
            round,
            center: frame_T_part.t,
            radius,
            cover,
        })
    }

    /// Signed distance from a point given in the part's frame (exact; negative inside).
    pub(crate) fn signed_point_distance_local(&self, p_frame: &V3) -> f64 {
        let r = &self.frame_T_part;
        let p = r.r.tr_mul(&(p_frame - r.t));
        match self.primitive {
            Primitive::Sphere { radius } => p.norm() - radius,
            Primitive::Capsule { radius, length } => {
                let h = 0.5 * length;
                let z = p.z.clamp(-h, h);
                (p - V3::new(0.0, 0.0, z)).norm() - radius
            }
            Primitive::Box { size } => {
                let q = V3::new(
                    p.x.abs() - 0.5 * size[0],
                    p.y.abs() - 0.5 * size[1],
                    p.z.abs() - 0.5 * size[2],
                );
                let outside = V3::new(q.x.max(0.0), q.y.max(0.0), q.z.max(0.0)).norm();
                outside + q.x.max(q.y).max(q.z).min(0.0)
            }
            Primitive::Cylinder { radius, length } => {
                let dr = (p.x * p.x + p.y * p.y).sqrt() - radius;
                let dz = p.z.abs() - 0.5 * length;
                let outside = (dr.max(0.0).powi(2) + dz.max(0.0).powi(2)).sqrt();
                outside + dr.max(dz).min(0.0)
            }
        }
    }
}

impl Part {
    /// Half-width of the part along the unit world direction `n`, its frame posed at `w`.
    #[inline]
    fn extent(&self, r_part: &Matrix3<f64>, n: &V3) -> f64 {
        let np = r_part.tr_mul(n);
        match self.primitive {
            Primitive::Box { size } => {
                0.5 * (size[0] * np.x.abs() + size[1] * np.y.abs() + size[2] * np.z.abs())
            }
            Primitive::Capsule { radius, length } => 0.5 * length * np.z.abs() + radius,
            Primitive::Cylinder { radius, length } => {
                0.5 * length * np.z.abs() + radius * (1.0 - np.z * np.z).max(0.0).sqrt()
            }
            Primitive::Sphere { radius } => radius,
        }
    }
}

/// Separating-axis lower bound of the distance between two posed parts: the largest gap
/// between their projections on a few candidate axes (box face normals, cylinder axes, the
/// centre-to-centre direction). Exact for face–vertex and face–face contacts of boxes.
pub(crate) fn axis_lower_bound(w1: &Rt, p1: &Part, w2: &Rt, p2: &Part) -> f64 {
    let r1 = w1.r * p1.frame_T_part.r;
    let r2 = w2.r * p2.frame_T_part.r;
    let d = apply(w2, &p2.center) - apply(w1, &p1.center);
    let mut lb = f64::NEG_INFINITY;
    // Axes of `a` (posed by ra): a's own half-width along them is known without a product.
    let mut own_axes = |a: &Part, ra: &Matrix3<f64>, b: &Part, rb: &Matrix3<f64>| match a.primitive
    {
        Primitive::Box { size } => {
            for (j, s) in size.iter().enumerate() {
                let n = ra.column(j).into_owned();
                lb = lb.max(n.dot(&d).abs() - 0.5 * s - b.extent(rb, &n));
            }
        }
        Primitive::Cylinder { radius, length } => {
            let u = ra.column(2).into_owned();
            lb = lb.max(u.dot(&d).abs() - 0.5 * length - b.extent(rb, &u));
            let radial = d - u * u.dot(&d);
            let n = radial.norm();
            if n > 1e-12 {
                lb = lb.max(n - radius - b.extent(rb, &(radial / n)));
            }
        }
        Primitive::Capsule { .. } | Primitive::Sphere { .. } => {}
    };
    own_axes(p1, &r1, p2, &r2);
    own_axes(p2, &r2, p1, &r1);
    let n = d.norm();
    if n > 1e-12 {
        let u = d / n;
        lb = lb.max(n - p1.extent(&r1, &u) - p2.extent(&r2, &u));
    }
    lb
}

/// Covering spheres of a box: cells along its longest axis, each cell's circumsphere.
fn box_cover(he: &V3) -> Vec<(V3, f64)> {
    let (a, b, c) = if he.x >= he.y && he.x >= he.z {
        (0, 1, 2)
    } else if he.y >= he.z {
        (1, 0, 2)
    } else {
        (2, 0, 1)
    };
    let n = ((he[a] / he[b].max(he[c])).ceil() as usize).clamp(1, 16);
    let s = 2.0 * he[a] / n as f64;
    let r = (0.25 * s * s + he[b] * he[b] + he[c] * he[c]).sqrt();
    (0..n)
        .map(|k| {
            let mut v = V3::zeros();
            v[a] = -he[a] + (k as f64 + 0.5) * s;
            (v, r)
        })
        .collect()
}

/// A part fixed in the world, with what the queries need precomputed.
#[derive(Debug, Clone)]
pub(crate) struct StaticPart {
    pub part: Part,
    pub geom_pose: PPose,
}

impl StaticPart {
    pub(crate) fn new(part: Part) -> StaticPart {
        StaticPart {
            geom_pose: ppose(&part.frame_T_geom),
            part,
        }
    }

    #[inline]
    pub(crate) fn signed_point_distance(&self, p_world: &V3) -> f64 {
        self.part.signed_point_distance_local(p_world)
    }

    /// Lower bound of the signed distance to a moving part, from its covering spheres. A
    /// union of spheres can overlap deeper than any one of them, so a negative value falls back
    /// to the bounding sphere's bound, which holds for penetration depths too.
    #[inline]
    pub(crate) fn cover_lower_bound(&self, world_T_frame: &Rt, part: &Part) -> f64 {
        let mut lb = f64::INFINITY;
        for (c, r) in &part.cover {
            let d = self.signed_point_distance(&apply(world_T_frame, c)) - r;
            lb = lb.min(d);
        }
        if lb >= 0.0 {
            lb
        } else {
            let sphere =
                self.signed_point_distance(&apply(world_T_frame, &part.center)) - part.radius;
            lb.min(sphere)
        }
    }
}

/// Closest points of segments [p1, q1] and [p2, q2] (Ericson, Real-Time Collision Detection
/// 5.1.9): returns the two points.
#[inline]
pub(crate) fn segment_segment(p1: &V3, q1: &V3, p2: &V3, q2: &V3) -> (V3, V3) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let eps = 1e-18;
    let (s, t);
    if a <= eps && e <= eps {
        return (*p1, *p2);
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 1e-12 * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (p1 + d1 * s, p2 + d2 * t)
}

fn unsupported(a: &Part, b: &Part, query: &'static str) -> CollisionError {
    CollisionError::Unsupported {
        a: a.name.clone(),
        b: b.name.clone(),
        query,
    }
}

/// Exact signed distance between part `p1` on frame `w1` and part `p2` on frame `w2` (both
/// frames in the world). Negative values are penetration depths.
pub(crate) fn exact_distance(
    w1: &Rt,
    p1: &Part,
    w2: &Rt,
    p2: &Part,
) -> Result<f64, CollisionError> {
    if let (Some((a1, b1, r1)), Some((a2, b2, r2))) = (&p1.round, &p2.round) {
        let (x, y) = segment_segment(
            &apply(w1, a1),
            &apply(w1, b1),
            &apply(w2, a2),
            &apply(w2, b2),
        );
        return Ok((x - y).norm() - r1 - r2);
    }
    let g1 = w1.compose(&p1.frame_T_geom);
    let g2 = w2.compose(&p2.frame_T_geom);
    exact_distance_geoms(&ppose(&inv_mul(&g1, &g2)), p1, p2)
}

/// Exact signed distance against a static part (its parry pose is precomputed).
pub(crate) fn exact_distance_static(
    w1: &Rt,
    p1: &Part,
    s: &StaticPart,
) -> Result<f64, CollisionError> {
    if p1.round.is_some() && s.part.round.is_some() {
        return exact_distance(w1, p1, &Rt::IDENTITY, &s.part);
    }
    let g1 = ppose(&w1.compose(&p1.frame_T_geom));
    exact_distance_geoms(&g1.inv_mul(&s.geom_pose), p1, &s.part)
}

fn exact_distance_geoms(pos12: &PPose, p1: &Part, p2: &Part) -> Result<f64, CollisionError> {
    let (c1, r1) = p1.geom.core();
    let (c2, r2) = p2.geom.core();
    let d = DefaultQueryDispatcher
        .distance(pos12, c1, c2)
        .map_err(|_| unsupported(p1, p2, "distance"))?
        .distance;
    if d > 0.0 {
        return Ok(d - r1 - r2);
    }
    // The cores touch or overlap: the penetration depth of the full shapes.
    match DefaultQueryDispatcher.contact(pos12, p1.geom.shape(), p2.geom.shape(), 0.0) {
        Ok(Some(c)) => Ok(c.dist.min(0.0)),
        Ok(None) => Ok(0.0),
        Err(_) => Err(unsupported(p1, p2, "contact")),
    }
}

/// Distance and world witness points of a pair (for reports: slower than [`exact_distance`]).
pub(crate) fn pair_details(
    w1: &Rt,
    p1: &Part,
    w2: &Rt,
    p2: &Part,
) -> Result<(f64, V3, V3), CollisionError> {
    if let (Some((a1, b1, r1)), Some((a2, b2, r2))) = (&p1.round, &p2.round) {
        let (x, y) = segment_segment(
            &apply(w1, a1),
            &apply(w1, b1),
            &apply(w2, a2),
            &apply(w2, b2),
        );
        let d = y - x;
        let n = d.norm();
        let dir = if n > 1e-15 { d / n } else { V3::z() };
        return Ok((n - r1 - r2, x + dir * *r1, y - dir * *r2));
    }
    let g1 = w1.compose(&p1.frame_T_geom);
    let g2 = w2.compose(&p2.frame_T_geom);
    details_geoms(&g1, &g2, &ppose(&inv_mul(&g1, &g2)), p1, p2)
}

/// [`pair_details`] against a static part, using its precomputed parry pose.
pub(crate) fn static_details(
    w1: &Rt,
    p1: &Part,
    s: &StaticPart,
) -> Result<(f64, V3, V3), CollisionError> {
    if p1.round.is_some() && s.part.round.is_some() {
        return pair_details(w1, p1, &Rt::IDENTITY, &s.part);
    }
    let g1 = w1.compose(&p1.frame_T_geom);
    let pos12 = ppose(&g1).inv_mul(&s.geom_pose);
    details_geoms(&g1, &s.part.frame_T_geom, &pos12, p1, &s.part)
}

fn details_geoms(
    g1: &Rt,
    g2: &Rt,
    pos12: &PPose,
    p1: &Part,
    p2: &Part,
) -> Result<(f64, V3, V3), CollisionError> {
    let (c1, r1) = p1.geom.core();
    let (c2, r2) = p2.geom.core();
    // parry's dispatcher sends box pairs to GJK here; its own box-box distance uses SAT.
    let cp = match (&p1.geom, &p2.geom) {
        (Geom::Cuboid(a), Geom::Cuboid(b)) => {
            parry3d_f64::query::details::closest_points_cuboid_cuboid(pos12, a, b, f64::MAX)
        }
        _ => DefaultQueryDispatcher
            .closest_points(pos12, c1, c2, f64::MAX)
            .map_err(|_| unsupported(p1, p2, "closest points"))?,
    };
    if let ClosestPoints::WithinMargin(x1, x2) = cp {
        // x1 in g1's frame, x2 in g2's frame.
        let x = apply(g1, &nvec(x1));
        let y = apply(g2, &nvec(x2));
        let d = y - x;
        let n = d.norm();
        if n > 0.0 {
            let dir = d / n;
            return Ok((n - r1 - r2, x + dir * r1, y - dir * r2));
        }
    }
    match DefaultQueryDispatcher.contact(pos12, p1.geom.shape(), p2.geom.shape(), 0.0) {
        Ok(Some(c)) => Ok((
            c.dist.min(0.0),
            apply(g1, &nvec(c.point1)),
            apply(g2, &nvec(c.point2)),
        )),
        Ok(None) => {
            let x = apply(g1, &V3::zeros());
            Ok((0.0, x, x))
        }
        Err(_) => Err(unsupported(p1, p2, "contact")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn at(x: f64, y: f64, z: f64) -> Rt {
        Rt {
            r: Matrix3::identity(),
            t: V3::new(x, y, z),
        }
    }

    #[test]
    fn covers_contain_random_surface_points_and_distances_agree() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let prims = [
            Primitive::Box {
                size: [0.3, 0.05, 0.02],
            },
            Primitive::Cylinder {
                radius: 0.02,
                length: 0.2,
            },
            Primitive::Cylinder {
                radius: 0.1,
                length: 0.02,
            },
            Primitive::Capsule {
                radius: 0.03,
                length: 0.25,
            },
            Primitive::Sphere { radius: 0.04 },
        ];
        let rot = Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        for prim in prims {
            let part = Part::new(
                "p",
                prim,
                Rt {
                    r: rot,
                    t: V3::new(0.1, 0.2, 0.3),
                },
            )
            .unwrap();
            let mut inside = 0;
            for _ in 0..20000 {
                // A random point inside the part's bounding sphere that lies inside the part.
                let v = V3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                let p = part.center + v * part.radius;
                if part.signed_point_distance_local(&p) <= 0.0 {
                    inside += 1;
                    let covered = part.cover.iter().any(|(c, r)| (p - c).norm() <= r + 1e-12);
                    assert!(covered, "{prim:?}: point {p} not covered");
                }
            }
            assert!(inside > 20, "{prim:?}: only {inside} points inside");
            // Exact distance from a small ball agrees with the signed point distance.
            let ball = Part::new("b", Primitive::Sphere { radius: 0.001 }, Rt::IDENTITY).unwrap();
            for _ in 0..200 {
                let p = V3::new(
                    rng.random_range(-0.5..0.7),
                    rng.random_range(-0.3..0.7),
                    rng.random_range(-0.2..0.8),
                );
                let expect = part.signed_point_distance_local(&p) - 0.001;
                let got = exact_distance(&at(p.x, p.y, p.z), &ball, &Rt::IDENTITY, &part).unwrap();
                if expect > 0.0 {
                    assert!(
                        (got - expect).abs() < 1e-6,
                        "{prim:?} at {p}: {got} vs {expect}"
                    );
                } else {
                    assert!(got <= 1e-9, "{prim:?} at {p}: {got} vs {expect}");
                }
            }
        }
    }

    #[test]
    fn lower_bounds_never_exceed_the_exact_distance() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let prims = [
            Primitive::Box {
                size: [0.2, 0.05, 0.03],
            },
            Primitive::Box {
                size: [0.01, 0.3, 0.16],
            },
            Primitive::Cylinder {
                radius: 0.03,
                length: 0.2,
            },
            Primitive::Cylinder {
                radius: 0.1,
                length: 0.02,
            },
            Primitive::Capsule {
                radius: 0.05,
                length: 0.15,
            },
            Primitive::Sphere { radius: 0.04 },
        ];
        let rand_rt = |rng: &mut rand_chacha::ChaCha8Rng, spread: f64| Rt {
            r: Rotation3::from_euler_angles(
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.0..3.0),
            )
            .into_inner(),
            t: V3::new(
                rng.random_range(-spread..spread),
                rng.random_range(-spread..spread),
                rng.random_range(-spread..spread),
            ),
        };
        let mut checked = 0;
        for a in prims {
            for b in prims {
                for _ in 0..300 {
                    let pa = Part::new("a", a, rand_rt(&mut rng, 0.05)).unwrap();
                    let pb = Part::new("b", b, rand_rt(&mut rng, 0.05)).unwrap();
                    let (wa, wb) = (rand_rt(&mut rng, 0.3), rand_rt(&mut rng, 0.3));
                    let exact = exact_distance(&wa, &pa, &wb, &pb).unwrap();
                    let axis = axis_lower_bound(&wa, &pa, &wb, &pb);
                    assert!(
                        axis <= exact + 1e-9,
                        "{a:?} / {b:?}: axis {axis} > exact {exact}"
                    );
                    // Covers against b as a static obstacle.
                    let sb =
                        StaticPart::new(Part::new("b", b, wb.compose(&pb.frame_T_part)).unwrap());
                    let cover = sb.cover_lower_bound(&wa, &pa);
                    assert!(
                        cover <= exact + 1e-9,
                        "{a:?} / {b:?}: cover {cover} > exact {exact}"
                    );
                    let (d2, _, _) = static_details(&wa, &pa, &sb).unwrap();
                    if exact > 1e-6 {
                        assert!((d2 - exact).abs() < 1e-6, "{a:?} / {b:?}: {d2} vs {exact}");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 3000, "{checked}");
        // Face to face, the axis bound is the distance.
        let wall = Part::new("w", prims[1], Rt::IDENTITY).unwrap();
        let palm = Part::new("p", prims[0], at(0.005 + 0.1 + 0.012, 0.02, 0.01)).unwrap();
        let lb = axis_lower_bound(&Rt::IDENTITY, &palm, &Rt::IDENTITY, &wall);
        assert!((lb - 0.012).abs() < 1e-12, "{lb}");
    }

    #[test]
    fn capsule_pair_uses_segments_and_reports_depth() {
        let c = Primitive::Capsule {
            radius: 0.05,
            length: 0.2,
        };
        let a = Part::new("a", c, Rt::IDENTITY).unwrap();
        let b = Part::new("b", c, at(0.08, 0.0, 0.0)).unwrap();
        let d = exact_distance(&Rt::IDENTITY, &a, &Rt::IDENTITY, &b).unwrap();
        assert!((d + 0.02).abs() < 1e-12, "{d}");
        let (d2, pa, pb) = pair_details(&Rt::IDENTITY, &a, &Rt::IDENTITY, &b).unwrap();
        assert!(
            (d2 - d).abs() < 1e-12 && (pa.x - 0.05).abs() < 1e-12 && (pb.x - 0.03).abs() < 1e-12
        );
    }
}

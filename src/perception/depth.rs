//! Depth images and lookups that skip invalid pixels (0 or NaN).
//!
//! Files: a 16-bit grayscale PNG in millimetres (`png_mm`, 0 = no data), or raw little-endian
//! float32 metres, row-major, `width * height * 4` bytes with the size given beside it (`f32_m`;
//! 0, negative or NaN = no data).

use super::camera::PinholeCamera;
use super::PerceptionError;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthFormat {
    /// 16-bit grayscale PNG, millimetres.
    PngMm,
    /// Raw little-endian float32, metres.
    F32M,
}

/// A depth image in metres along the optical axis; invalid pixels are NaN.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl DepthImage {
    pub fn new_invalid(width: usize, height: usize) -> DepthImage {
        DepthImage {
            width,
            height,
            data: vec![f32::NAN; width * height],
        }
    }

    /// Depth at pixel (column, row), when valid (finite and > 0).
    #[inline]
    pub fn get(&self, col: usize, row: usize) -> Option<f64> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let z = self.data[row * self.width + col];
        (z.is_finite() && z > 0.0).then_some(z as f64)
    }

    #[inline]
    pub fn set(&mut self, col: usize, row: usize, z: f32) {
        if col < self.width && row < self.height {
            self.data[row * self.width + col] = z;
        }
    }

    pub fn valid_count(&self) -> usize {
        self.data
            .iter()
            .filter(|z| z.is_finite() && **z > 0.0)
            .count()
    }

    pub fn load(
        path: &Path,
        format: DepthFormat,
        size: Option<(u32, u32)>,
    ) -> Result<DepthImage, PerceptionError> {
        match format {
            DepthFormat::PngMm => {
                let img = Self::load_png_mm(path)?;
                if let Some((w, h)) = size {
                    if (w as usize, h as usize) != (img.width, img.height) {
                        return Err(PerceptionError::Depth {
                            path: path.display().to_string(),
                            reason: format!(
                                "the file is {}x{} but depth.width/height say {w}x{h}",
                                img.width, img.height
                            ),
                        });
                    }
                }
                Ok(img)
            }
            DepthFormat::F32M => {
                let Some((w, h)) = size else {
                    return Err(PerceptionError::Depth {
                        path: path.display().to_string(),
                        reason: "format f32_m needs depth.width and depth.height".into(),
                    });
                };
                Self::load_f32_m(path, w as usize, h as usize)
            }
        }
    }

    pub fn load_png_mm(path: &Path) -> Result<DepthImage, PerceptionError> {
        let err = |reason: String| PerceptionError::Depth {
            path: path.display().to_string(),
            reason,
        };
        let file = std::fs::File::open(path).map_err(|e| err(format!("cannot open: {e}")))?;
        let decoder = png::Decoder::new(std::io::BufReader::new(file));
        let mut reader = decoder
            .read_info()
            .map_err(|e| err(format!("not a readable PNG: {e}")))?;
        let info = reader.info();
        if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen
        {
            return Err(err(format!(
                "expected a 16-bit grayscale PNG (millimetres), got {:?} at {:?} bits",
                info.color_type, info.bit_depth
            )));
        }
        let (width, height) = (info.width as usize, info.height as usize);
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| err("image too large".into()))?;
        let mut buf = vec![0u8; size];
        reader
            .next_frame(&mut buf)
            .map_err(|e| err(format!("cannot decode: {e}")))?;
        let data = buf
            .chunks_exact(2)
            .take(width * height)
            .map(|b| {
                let mm = u16::from_be_bytes([b[0], b[1]]);
                if mm == 0 {
                    f32::NAN
                } else {
                    mm as f32 * 1e-3
                }
            })
            .collect();
        Ok(DepthImage {
            width,
            height,
            data,
        })
    }

    pub fn load_f32_m(
        path: &Path,
        width: usize,
        height: usize,
    ) -> Result<DepthImage, PerceptionError> {
        let bytes = std::fs::read(path).map_err(|e| PerceptionError::Depth {
            path: path.display().to_string(),
            reason: format!("cannot read: {e}"),
        })?;
        if bytes.len() != width * height * 4 {
            return Err(PerceptionError::Depth {
                path: path.display().to_string(),
                reason: format!(
                    "expected {width}x{height}x4 = {} bytes of float32, the file has {}",
                    width * height * 4,
                    bytes.len()
                ),
            });
        }
        let data = bytes
            .chunks_exact(4)
            .map(|b| {
                let z = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                if z.is_finite() && z > 0.0 {
                    z
                } else {
                    f32::NAN
                }
            })
            .collect();
        Ok(DepthImage {
            width,
            height,
            data,
        })
    }

    /// Writes a 16-bit PNG in millimetres (rounded; invalid and out-of-range pixels become 0).
    pub fn save_png_mm(&self, path: &Path) -> Result<(), PerceptionError> {
        let err = |reason: String| PerceptionError::Depth {
            path: path.display().to_string(),
            reason,
        };
        let file = std::fs::File::create(path).map_err(|e| err(format!("cannot create: {e}")))?;
        let mut enc = png::Encoder::new(
            std::io::BufWriter::new(file),
            self.width as u32,
            self.height as u32,
        );
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Sixteen);
        enc.set_compression(png::Compression::High);
        let mut writer = enc.write_header().map_err(|e| err(e.to_string()))?;
        let mut buf = Vec::with_capacity(self.data.len() * 2);
        for z in &self.data {
            let mm = if z.is_finite() && *z > 0.0 {
                (*z as f64 * 1e3).round().clamp(0.0, 65535.0) as u16
            } else {
                0
            };
            buf.extend_from_slice(&mm.to_be_bytes());
        }
        writer
            .write_image_data(&buf)
            .map_err(|e| err(e.to_string()))?;
        writer.finish().map_err(|e| err(e.to_string()))
    }

    pub fn save_f32_m(&self, path: &Path) -> Result<(), PerceptionError> {
        let bytes: Vec<u8> = self.data.iter().flat_map(|z| z.to_le_bytes()).collect();
        std::fs::write(path, bytes).map_err(|e| PerceptionError::Depth {
            path: path.display().to_string(),
            reason: format!("cannot write: {e}"),
        })
    }
}

/// Affine map from colour-image pixels to depth-image pixels, `[u_d, v_d] = M [u, v, 1]`
/// (seed 002, Eqs. 2-3 are of this form).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PixelMap(pub [[f64; 3]; 2]);

impl PixelMap {
    pub const IDENTITY: PixelMap = PixelMap([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);

    /// The map between two pinhole cameras with the same optical centre and axes:
    /// `K_depth K_colour^-1`.
    pub fn between(colour: &PinholeCamera, depth: &PinholeCamera) -> PixelMap {
        let sx = depth.fx / colour.fx;
        let sy = depth.fy / colour.fy;
        PixelMap([
            [sx, 0.0, depth.cx - sx * colour.cx],
            [0.0, sy, depth.cy - sy * colour.cy],
        ])
    }

    #[inline]
    pub fn apply(&self, u: f64, v: f64) -> (f64, f64) {
        let m = &self.0;
        (
            m[0][0] * u + m[0][1] * v + m[0][2],
            m[1][0] * u + m[1][1] * v + m[1][2],
        )
    }

    pub fn problems(&self, what: &str) -> Vec<String> {
        let m = &self.0;
        let mut p = Vec::new();
        if !m.iter().flatten().all(|v| v.is_finite()) {
            p.push(format!("{what}: values must be finite"));
        }
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        if det.abs() < 1e-9 {
            p.push(format!(
                "{what}: the 2x2 part is singular (determinant {det})"
            ));
        }
        p
    }
}

/// Settings of the local 3D lookup of one image point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LookupSettings {
    /// Half size of the square window around the point, in depth pixels (2 = 5×5).
    pub window_radius_px: u32,
    /// Fewest valid pixels in the window for a lookup.
    pub min_valid: u32,
    /// Pixels farther than this from the window's median depth are another surface (m).
    pub depth_gate: f64,
}

impl Default for LookupSettings {
    fn default() -> Self {
        LookupSettings {
            window_radius_px: 2,
            min_valid: 5,
            depth_gate: 0.01,
        }
    }
}

impl LookupSettings {
    pub fn problems(&self, what: &str) -> Vec<String> {
        let mut p = Vec::new();
        if self.min_valid == 0 {
            p.push(format!("{what}.min_valid: must be at least 1"));
        }
        let window = (2 * self.window_radius_px + 1).pow(2);
        if self.min_valid > window {
            p.push(format!(
                "{what}.min_valid: {} is more than the {window} pixels of the window",
                self.min_valid
            ));
        }
        if !(self.depth_gate.is_finite() && self.depth_gate > 0.0) {
            p.push(format!(
                "{what}.depth_gate: must be positive, got {}",
                self.depth_gate
            ));
        }
        p
    }
}

/// A plane through `centroid` with unit `normal`, and the RMS distance of its points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub centroid: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub rms: f64,
    pub count: usize,
}

impl Plane {
    /// Where the ray `t * dir` (from the camera centre) meets the plane, if in front.
    pub fn intersect_ray(&self, dir: &Vector3<f64>) -> Option<Vector3<f64>> {
        let d = self.normal.dot(dir);
        if d.abs() < 1e-9 {
            return None;
        }
        let t = self.normal.dot(&self.centroid) / d;
        (t > 0.0).then(|| dir * t)
    }

    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.centroid).dot(&self.normal)
    }
}

/// Least-squares plane of the points (seed 000, Appendix A: the normal is the singular vector
/// of the centred points with the smallest singular value).
pub fn fit_plane(points: &[Vector3<f64>]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let centroid = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let y = p - centroid;
        cov += y * y.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    // Degenerate (collinear) point sets have two near-zero eigenvalues.
    let mut sorted: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    if sorted[1] <= 1e-12 * sorted[2].max(1e-300) {
        return None;
    }
    let normal = eig.eigenvectors.column(imin).into_owned().normalize();
    let rms = (eig.eigenvalues[imin].max(0.0) / n).sqrt();
    Some(Plane {
        centroid,
        normal,
        rms,
        count: points.len(),
    })
}

/// Fits a plane, then refits without the points farther than `k` robust sigmas (MAD) or
/// `floor`, whichever is larger; repeats a few times. Robust to a few stray pixels of other
/// surfaces, not to a large share of them: its start plane is the least-squares plane of all
/// points, and when that plane is tilted the MAD gate keeps every point (see
/// [`prefer_msac`]).
pub fn fit_plane_robust(points: &[Vector3<f64>], floor: f64, k: f64) -> Option<Plane> {
    let mut inliers: Vec<Vector3<f64>> = points.to_vec();
    let mut plane = fit_plane(&inliers)?;
    for _ in 0..4 {
        let mut d: Vec<f64> = points.iter().map(|p| plane.distance(p).abs()).collect();
        let mut sorted = d.clone();
        sorted.sort_by(f64::total_cmp);
        let mad = sorted[sorted.len() / 2];
        let gate = (k * 1.4826 * mad).max(floor);
        let next: Vec<Vector3<f64>> = points
            .iter()
            .zip(d.iter_mut())
            .filter(|(_, d)| **d <= gate)
            .map(|(p, _)| *p)
            .collect();
        if next.len() < 3 || next.len() == inliers.len() {
            break;
        }
        inliers = next;
        plane = fit_plane(&inliers)?;
    }
    Some(plane)
}

/// Random triples tried by [`fit_plane_msac`]: with half of the points on other surfaces a
/// triple lies on the plane with probability 1/8, so all 200 miss it with probability < 1e-11.
const PLANE_SAMPLES: usize = 200;
/// Fixed seed of those triples: the same points always give the same plane.
const PLANE_SEED: u64 = 0x0005_eed0_00f9_1a4e;

fn median_in_place(v: &mut [f64]) -> f64 {
    let h = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(h, f64::total_cmp);
    *m
}

/// A robust plane: of seeded random triples of the points, the plane with the least truncated
/// squared distances `sum min(d², floor²)` (MSAC: the most points within `floor`, the closest
/// first); the least-squares plane of those within `floor` of it; and the least-squares plane
/// of the points within `max(k σ, floor)` of that one. σ is the robust scale (1.4826 MAD) of
/// the consensus only, so that the points of another surface (a height step, a neighbour)
/// cannot widen the gate, as they do when the start is the least-squares plane of all points.
/// `count` and `rms` are those of the final inliers. None below 3 points, or when no triple
/// spans a plane.
pub fn fit_plane_msac(points: &[Vector3<f64>], floor: f64, k: f64) -> Option<Plane> {
    let n = points.len();
    if n < 3 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(PLANE_SEED);
    let cap = floor * floor;
    let mut best: Option<(f64, Vector3<f64>, Vector3<f64>)> = None;
    for _ in 0..PLANE_SAMPLES {
        let (i, j, l) = (
            rng.random_range(0..n),
            rng.random_range(0..n),
            rng.random_range(0..n),
        );
        if i == j || j == l || i == l {
            continue;
        }
        let (a, b) = (points[j] - points[i], points[l] - points[i]);
        let c = a.cross(&b);
        // Nearly collinear triples give no direction worth scoring.
        if c.norm() <= 1e-6 * a.norm() * b.norm() {
            continue;
        }
        let normal = c.normalize();
        let cost: f64 = points
            .iter()
            .map(|p| (p - points[i]).dot(&normal).powi(2).min(cap))
            .sum();
        if best.is_none_or(|(b, _, _)| cost < b) {
            best = Some((cost, points[i], normal));
        }
    }
    let (_, origin, normal) = best?;
    let select = |keep: &dyn Fn(&Vector3<f64>) -> bool| -> Vec<Vector3<f64>> {
        points.iter().filter(|p| keep(p)).copied().collect()
    };
    // The consensus refitted, then widened once to k σ of that fit: a refit loop would let
    // a few points of a step a few σ away tilt the plane towards it, take in more, and so on.
    let consensus = select(&|p| (p - origin).dot(&normal).abs() <= floor);
    let first = fit_plane(&consensus)?;
    let mut d: Vec<f64> = consensus.iter().map(|p| first.distance(p).abs()).collect();
    let gate = (k * 1.4826 * median_in_place(&mut d)).max(floor);
    let inliers = select(&|p| first.distance(p).abs() <= gate);
    fit_plane(&inliers).or(Some(first))
}

/// The MSAC plane replaces the plain one when its inliers' rms is below this share of the plain
/// plane's. Measured on clean synthetic bobbins, 80 scenes: 0.92-1.0 at 1 mm of depth noise,
/// 0.80-1.0 at 2 mm (the curved patch's rim); with a neighbour in the cloud 0.67-0.75.
const ROBUST_RMS_SHARE: f64 = 0.8;

/// `plain` (a fit of all of `points`), unless the MSAC plane of the same points
/// ([`fit_plane_msac`] with `floor` and `k`) fits its inliers markedly better: then part of the
/// points lie on another surface (a height step, a neighbour) and pulled `plain` off. A clean
/// cloud keeps `plain` exactly, so what the estimators give on it does not change.
pub fn prefer_msac(points: &[Vector3<f64>], plain: Plane, floor: f64, k: f64) -> Plane {
    match fit_plane_msac(points, floor, k) {
        Some(robust) if robust.rms < ROBUST_RMS_SHARE * plain.rms => robust,
        _ => plain,
    }
}

/// A depth image together with the camera it was taken with and the colour → depth pixel map.
/// Both cameras share the optical centre and axes (a registered RGB-D pair), so 3D points
/// are in the colour camera's frame.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    pub image: &'a DepthImage,
    pub colour: PinholeCamera,
    pub depth: PinholeCamera,
    pub map: PixelMap,
}

/// Why a depth lookup gave nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct LookupFailure(pub String);

impl<'a> DepthView<'a> {
    /// Depth pixel (fractional) of a colour pixel.
    pub fn depth_pixel(&self, u: f64, v: f64) -> (f64, f64) {
        self.map.apply(u, v)
    }

    /// The camera-frame point of depth pixel (col, row), when valid.
    #[inline]
    pub fn point_at(&self, col: usize, row: usize) -> Option<Vector3<f64>> {
        self.image
            .get(col, row)
            .map(|z| self.depth.back_project(col as f64, row as f64, z))
    }

    /// Valid points of the depth pixels within `radius` (square window) of the colour pixel.
    pub fn window_points(&self, u: f64, v: f64, radius: u32) -> Vec<Vector3<f64>> {
        let (ud, vd) = self.depth_pixel(u, v);
        let (ci, ri) = ((ud + 0.5).floor() as i64, (vd + 0.5).floor() as i64);
        let r = radius as i64;
        let mut out = Vec::with_capacity(((2 * r + 1) * (2 * r + 1)) as usize);
        for row in (ri - r)..=(ri + r) {
            for col in (ci - r)..=(ci + r) {
                if col < 0 || row < 0 {
                    continue;
                }
                if let Some(p) = self.point_at(col as usize, row as usize) {
                    out.push(p);
                }
            }
        }
        out
    }

    /// The `n` valid depth points nearest (in the image) to the colour pixel, searching at
    /// most `max_radius` depth pixels away.
    pub fn nearest_points(&self, u: f64, v: f64, n: usize, max_radius: u32) -> Vec<Vector3<f64>> {
        self.nearest_points_near(u, v, n, max_radius, None)
    }

    /// As [`Self::nearest_points`], counting only points within `near.1` (m) of `near.0`
    /// (pixels of other surfaces behind or in front are skipped).
    pub fn nearest_points_near(
        &self,
        u: f64,
        v: f64,
        n: usize,
        max_radius: u32,
        near: Option<(Vector3<f64>, f64)>,
    ) -> Vec<Vector3<f64>> {
        let (ud, vd) = self.depth_pixel(u, v);
        let (ci, ri) = ((ud + 0.5).floor() as i64, (vd + 0.5).floor() as i64);
        let mut found: Vec<(f64, Vector3<f64>)> = Vec::new();
        let mut radius = 0i64;
        // Grow square rings until the disc of the current radius holds n points.
        while radius <= max_radius as i64 {
            for row in (ri - radius)..=(ri + radius) {
                for col in (ci - radius)..=(ci + radius) {
                    let on_ring = (row - ri).abs() == radius || (col - ci).abs() == radius;
                    if !on_ring || col < 0 || row < 0 {
                        continue;
                    }
                    if let Some(p) = self.point_at(col as usize, row as usize) {
                        if near.is_some_and(|(c, r)| (p - c).norm() > r) {
                            continue;
                        }
                        let d2 = (col as f64 - ud).powi(2) + (row as f64 - vd).powi(2);
                        found.push((d2, p));
                    }
                }
            }
            let within = found
                .iter()
                .filter(|(d2, _)| *d2 <= (radius as f64).powi(2))
                .count();
            if within >= n {
                break;
            }
            radius += 1;
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0));
        found.into_iter().take(n).map(|(_, p)| p).collect()
    }

    /// The 3D point seen at colour pixel (u, v): the plane of the valid window pixels near the
    /// window's median depth, cut by the pixel's ray. Holes and stray pixels of other surfaces
    /// are skipped; falls back to the median depth where the plane is ill-defined.
    pub fn surface_point(
        &self,
        u: f64,
        v: f64,
        s: &LookupSettings,
    ) -> Result<Vector3<f64>, LookupFailure> {
        let pts = self.window_points(u, v, s.window_radius_px);
        if pts.len() < s.min_valid as usize {
            return Err(LookupFailure(format!(
                "{} valid depth pixels around ({u:.1}, {v:.1}), at least {} needed",
                pts.len(),
                s.min_valid
            )));
        }
        let mut zs: Vec<f64> = pts.iter().map(|p| p.z).collect();
        zs.sort_by(f64::total_cmp);
        let median = zs[zs.len() / 2];
        let near: Vec<Vector3<f64>> = pts
            .into_iter()
            .filter(|p| (p.z - median).abs() <= s.depth_gate)
            .collect();
        if near.len() < s.min_valid as usize {
            return Err(LookupFailure(format!(
                "{} depth pixels around ({u:.1}, {v:.1}) agree on one surface, at least {} needed",
                near.len(),
                s.min_valid
            )));
        }
        let ray = self.colour.ray(u, v);
        if near.len() >= 6 {
            if let Some(plane) = fit_plane(&near) {
                if let Some(p) = plane.intersect_ray(&ray) {
                    if (p.z - median).abs() <= s.depth_gate {
                        return Ok(p);
                    }
                }
            }
        }
        let mut zs: Vec<f64> = near.iter().map(|p| p.z).collect();
        zs.sort_by(f64::total_cmp);
        Ok(ray * zs[zs.len() / 2])
    }
}

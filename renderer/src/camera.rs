//! Camera models. Camera frames use OpenCV axes (x right, y down, z forward); poses are
//! `world_from_camera` isometries, so `world_from_camera * point_in_camera = point_in_world`.
//! Pixel centres sit at `(x + 0.5, y + 0.5)` (gsplat's convention).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use std::f32::consts::PI;

/// Errors building a camera from user input.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("camera intrinsics are invalid: {0}")]
    Intrinsics(String),
    #[error("camera pose is invalid: {0}")]
    Pose(String),
}

/// Pinhole intrinsics in pixels, with the image size they belong to.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
}

impl Intrinsics {
    /// Square pixels with the principal point at the image centre and the given horizontal FoV.
    #[must_use]
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f32) -> Self {
        let f = width as f32 / (2.0 * (hfov_rad / 2.0).tan());
        Self { fx: f, fy: f, cx: width as f32 / 2.0, cy: height as f32 / 2.0, width, height }
    }

    /// Checks that focal lengths are positive and finite and the image is non-empty.
    pub fn validate(&self) -> Result<(), CameraError> {
        let finite = [self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite());
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CameraError::Intrinsics(format!(
                "focal lengths must be positive and all values finite, got fx={} fy={} cx={} cy={}",
                self.fx, self.fy, self.cx, self.cy
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(CameraError::Intrinsics(format!("image size must be non-zero, got {}x{}", self.width, self.height)));
        }
        Ok(())
    }

    /// Horizontal field of view in radians.
    #[must_use]
    pub fn hfov_rad(&self) -> f32 {
        2.0 * (self.width as f32 / (2.0 * self.fx)).atan()
    }

    /// Projects a camera-frame point to continuous pixel coordinates (no bounds check).
    #[must_use]
    pub fn project(&self, point_in_camera: &Vector3<f32>) -> Option<(f32, f32)> {
        (point_in_camera.z > 0.0)
            .then(|| (self.fx * point_in_camera.x / point_in_camera.z + self.cx, self.fy * point_in_camera.y / point_in_camera.z + self.cy))
    }

    /// The camera-frame ray direction (z = 1) through continuous pixel coordinates.
    #[must_use]
    pub fn unproject(&self, u: f32, v: f32) -> Vector3<f32> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

/// Builds a `world_from_camera` pose looking from `eye` toward `target`, with `up` giving the
/// world's up direction (the camera's -y). Errors when the view direction is degenerate.
pub fn look_at(eye: &Point3<f32>, target: &Point3<f32>, up: &Vector3<f32>) -> Result<Isometry3<f32>, CameraError> {
    let forward = target - eye;
    if !(forward.norm() > 1e-9) || !forward.iter().all(|v| v.is_finite()) {
        return Err(CameraError::Pose(format!("eye {eye:?} and target {target:?} must differ and be finite")));
    }
    let z = forward.normalize();
    let right = z.cross(up);
    if !(right.norm() > 1e-6) {
        return Err(CameraError::Pose(format!("up {up:?} is parallel to the view direction {z:?}")));
    }
    let x = right.normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(Isometry3::from_parts(Translation3::from(eye.coords), UnitQuaternion::from_rotation_matrix(&rotation)))
}

/// Builds a pose from 16 numbers: a row-major 4x4 camera-to-world matrix with OpenCV axes.
/// The rotation part must be orthonormal with determinant +1 (within 1e-3) and the last row
/// `0 0 0 1`.
pub fn pose_from_row_major(m: &[f32; 16]) -> Result<Isometry3<f32>, CameraError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(CameraError::Pose("pose matrix contains NaN or infinity".into()));
    }
    let last_row_ok = m[12].abs() < 1e-6 && m[13].abs() < 1e-6 && m[14].abs() < 1e-6 && (m[15] - 1.0).abs() < 1e-6;
    if !last_row_ok {
        return Err(CameraError::Pose(format!("last row must be 0 0 0 1, got {} {} {} {}", m[12], m[13], m[14], m[15])));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let orthonormality = (r.transpose() * r - Matrix3::identity()).abs().max();
    if orthonormality > 1e-3 || (r.determinant() - 1.0).abs() > 1e-3 {
        return Err(CameraError::Pose(format!("rotation part is not a rotation (|R^T R - I| = {orthonormality:.2e}, det = {:.4})", r.determinant())));
    }
    let rotation = UnitQuaternion::from_matrix(&r);
    Ok(Isometry3::from_parts(Translation3::new(m[3], m[7], m[11]), rotation))
}

/// A pinhole camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    pub world_from_camera: Isometry3<f32>,
    pub intrinsics: Intrinsics,
}

/// How the panorama's per-view intrinsics are derived from the two fields of view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PanoramaIntrinsics {
    /// fx from the horizontal FoV and width, fy from the vertical FoV and height, principal
    /// point at the image centre: every pixel row then spans the stated vertical FoV.
    #[default]
    PerAxisFov,
    /// Appendix A of the paper taken literally: fx = fy = W / (2 tan(hFoV / 2)) and
    /// cx = cy = W / 2. With W = 120 and H = 150 this gives a 130 deg vertical FoV whose
    /// principal point is off-centre; kept for reproducing the paper's exact numbers.
    PaperLiteral,
}

/// The paper's panoramic virtual camera (appendix A): `round(2 pi / hFoV)` pinhole views
/// evenly spaced in yaw around the rig's vertical axis, concatenated left to right.
/// The rig frame uses OpenCV axes with y pointing down (along gravity); the middle of the
/// concatenated image looks along the rig's +z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanoramaCamera {
    pub world_from_rig: Isometry3<f32>,
    pub view_width: u32,
    pub view_height: u32,
    pub hfov_rad: f32,
    pub vfov_rad: f32,
    pub intrinsics_rule: PanoramaIntrinsics,
}

impl PanoramaCamera {
    /// The paper's values: 120 deg x 150 deg views of 120 x 150 pixels.
    #[must_use]
    pub fn paper(world_from_rig: Isometry3<f32>) -> Self {
        Self {
            world_from_rig,
            view_width: 120,
            view_height: 150,
            hfov_rad: 120f32.to_radians(),
            vfov_rad: 150f32.to_radians(),
            intrinsics_rule: PanoramaIntrinsics::PerAxisFov,
        }
    }

    /// Number of views, `round(2 pi / hFoV)`, at least 1.
    #[must_use]
    pub fn view_count(&self) -> u32 {
        ((2.0 * PI / self.hfov_rad).round() as u32).max(1)
    }

    /// Width of the concatenated image in pixels.
    #[must_use]
    pub fn width(&self) -> u32 {
        self.view_width * self.view_count()
    }

    #[must_use]
    pub fn height(&self) -> u32 {
        self.view_height
    }

    /// Per-view intrinsics.
    #[must_use]
    pub fn view_intrinsics(&self) -> Intrinsics {
        let (w, h) = (self.view_width as f32, self.view_height as f32);
        let fx = w / (2.0 * (self.hfov_rad / 2.0).tan());
        match self.intrinsics_rule {
            PanoramaIntrinsics::PerAxisFov => {
                Intrinsics { fx, fy: h / (2.0 * (self.vfov_rad / 2.0).tan()), cx: w / 2.0, cy: h / 2.0, width: self.view_width, height: self.view_height }
            }
            PanoramaIntrinsics::PaperLiteral => Intrinsics { fx, fy: fx, cx: w / 2.0, cy: w / 2.0, width: self.view_width, height: self.view_height },
        }
    }

    /// Yaw of view `i`'s optical axis relative to the rig's +z, positive to the right.
    #[must_use]
    pub fn view_yaw_rad(&self, i: u32) -> f32 {
        let n = self.view_count();
        (i as f32 - (n as f32 - 1.0) / 2.0) * (2.0 * PI / n as f32)
    }

    /// The pinhole cameras of every view, left to right.
    #[must_use]
    pub fn views(&self) -> Vec<PinholeCamera> {
        let intrinsics = self.view_intrinsics();
        (0..self.view_count())
            .map(|i| {
                // Rotating about the rig's y (down) axis by +yaw turns +z toward +x (right).
                let rig_from_view = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.view_yaw_rad(i));
                PinholeCamera { world_from_camera: self.world_from_rig * Isometry3::from_parts(Translation3::identity(), rig_from_view), intrinsics }
            })
            .collect()
    }

    /// The direction (in the rig frame) through a pixel of the concatenated image, with
    /// its yaw (positive right) and pitch (positive up) in radians.
    #[must_use]
    pub fn pixel_direction(&self, u: f32, v: f32) -> (Vector3<f32>, f32, f32) {
        let n = self.view_count();
        let view = ((u / self.view_width as f32).floor() as i64).clamp(0, i64::from(n) - 1) as u32;
        let local_u = u - (view * self.view_width) as f32;
        let ray = self.view_intrinsics().unproject(local_u, v);
        let rig_from_view = Rotation3::from_axis_angle(&Vector3::y_axis(), self.view_yaw_rad(view));
        let d = (rig_from_view * ray).normalize();
        let yaw = d.x.atan2(d.z);
        let pitch = (-d.y).atan2(d.x.hypot(d.z));
        (d, yaw, pitch)
    }

    /// The pixel of the concatenated image that sees the rig-frame direction `d`, if any.
    #[must_use]
    pub fn project_direction(&self, d: &Vector3<f32>) -> Option<(f32, f32)> {
        let intrinsics = self.view_intrinsics();
        for i in 0..self.view_count() {
            let view_from_rig = Rotation3::from_axis_angle(&Vector3::y_axis(), -self.view_yaw_rad(i));
            let p = view_from_rig * d;
            if let Some((u, v)) = intrinsics.project(&p)
                && (0.0..self.view_width as f32).contains(&u)
                && (0.0..self.view_height as f32).contains(&v)
            {
                return Some((u + (i * self.view_width) as f32, v));
            }
        }
        None
    }
}

/// An orthographic camera looking along its +z, with a band of camera depths outside which
/// Gaussians (by their means) are dropped. Used top-down for the exploration map and the BEV.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrthographicCamera {
    pub world_from_camera: Isometry3<f32>,
    pub width: u32,
    pub height: u32,
    pub metres_per_pixel: f32,
    /// Gaussians whose camera-frame z lies outside `[near, far]` are not drawn.
    pub depth_band_m: (f32, f32),
}

impl OrthographicCamera {
    /// A top-down view centred on `centre` (world), looking along `-up`, with `image_down` the
    /// world direction that points down the image. Only Gaussians whose height (coordinate along
    /// `up`) lies in `height_band_m` are drawn. The camera sits 1 cm above the band's top, so the
    /// depth of a point is `band_top + 0.01 - height`.
    pub fn top_down(
        centre: &Point3<f32>,
        up: &Unit<Vector3<f32>>,
        image_down: &Vector3<f32>,
        width: u32,
        height: u32,
        metres_per_pixel: f32,
        height_band_m: (f32, f32),
    ) -> Result<Self, CameraError> {
        if !(metres_per_pixel > 0.0) || !metres_per_pixel.is_finite() {
            return Err(CameraError::Intrinsics(format!("metres per pixel must be positive, got {metres_per_pixel}")));
        }
        if width == 0 || height == 0 {
            return Err(CameraError::Intrinsics(format!("image size must be non-zero, got {width}x{height}")));
        }
        let (lo, hi) = height_band_m;
        if !(lo <= hi) || !lo.is_finite() || !hi.is_finite() {
            return Err(CameraError::Intrinsics(format!("height band must be finite with min <= max, got {height_band_m:?}")));
        }
        let z = -up.into_inner();
        let y_raw = image_down - z * z.dot(image_down);
        if !(y_raw.norm() > 1e-6) {
            return Err(CameraError::Pose(format!("image_down {image_down:?} is parallel to up {up:?}")));
        }
        let y = y_raw.normalize();
        let x = y.cross(&z);
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let margin = 0.01;
        let camera_height = hi + margin;
        let along = up.dot(&centre.coords);
        let eye = centre.coords + up.into_inner() * (camera_height - along);
        Ok(Self {
            world_from_camera: Isometry3::from_parts(Translation3::from(eye), UnitQuaternion::from_rotation_matrix(&rotation)),
            width,
            height,
            metres_per_pixel,
            depth_band_m: (margin, camera_height - lo),
        })
    }

    /// Pixel coordinates of a camera-frame point.
    #[must_use]
    pub fn project(&self, point_in_camera: &Vector3<f32>) -> (f32, f32) {
        (point_in_camera.x / self.metres_per_pixel + self.width as f32 / 2.0, point_in_camera.y / self.metres_per_pixel + self.height as f32 / 2.0)
    }

    /// Pixel coordinates of a world point.
    #[must_use]
    pub fn project_world(&self, point_in_world: &Point3<f32>) -> (f32, f32) {
        let p = self.world_from_camera.inverse_transform_point(point_in_world);
        self.project(&p.coords)
    }

    /// The world point on the camera plane (camera z = 0) under continuous pixel `(u, v)`.
    #[must_use]
    pub fn unproject_to_plane(&self, u: f32, v: f32) -> Point3<f32> {
        let p = Point3::new((u - self.width as f32 / 2.0) * self.metres_per_pixel, (v - self.height as f32 / 2.0) * self.metres_per_pixel, 0.0);
        self.world_from_camera * p
    }
}

/// Any camera the renderer can draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Camera {
    Pinhole(PinholeCamera),
    Panorama(PanoramaCamera),
    Orthographic(OrthographicCamera),
}

impl Camera {
    /// Output image size in pixels.
    #[must_use]
    pub fn size(&self) -> (u32, u32) {
        match self {
            Self::Pinhole(c) => (c.intrinsics.width, c.intrinsics.height),
            Self::Panorama(c) => (c.width(), c.height()),
            Self::Orthographic(c) => (c.width, c.height),
        }
    }
}

impl From<PinholeCamera> for Camera {
    fn from(c: PinholeCamera) -> Self {
        Self::Pinhole(c)
    }
}
impl From<PanoramaCamera> for Camera {
    fn from(c: PanoramaCamera) -> Self {
        Self::Panorama(c)
    }
}
impl From<OrthographicCamera> for Camera {
    fn from(c: OrthographicCamera) -> Self {
        Self::Orthographic(c)
    }
}

/// A pinhole camera that frames the central 98% of a splat set's means, looking from an
/// elevation of 25 degrees above the horizon (horizon = plane orthogonal to `up`).
pub fn frame_all(g: &crate::gaussians::GaussianSet, up: &Vector3<f32>, hfov_rad: f32, width: u32, height: u32) -> Result<PinholeCamera, CameraError> {
    let (lo, hi) = g.robust_bounds(0.98).ok_or_else(|| CameraError::Pose("cannot frame an empty splat set".into()))?;
    let up = up.try_normalize(1e-9).ok_or_else(|| CameraError::Pose("up vector is zero".into()))?;
    let centre = Point3::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0);
    let radius = (Vector3::from(hi) - Vector3::from(lo)).norm().max(1e-6) / 2.0;
    // Forward: the first world axis (z, x, y) that is not close to up, made horizontal.
    let forward =
        [Vector3::z(), Vector3::x(), Vector3::y()].into_iter().map(|a| a - up * up.dot(&a)).find(|h| h.norm() > 0.5).map_or_else(Vector3::x, |h| h.normalize());
    let intrinsics = Intrinsics::from_hfov(width, height, hfov_rad);
    let vfov = 2.0 * (height as f32 / (2.0 * intrinsics.fy)).atan();
    let half_fov = (hfov_rad.min(vfov) / 2.0).max(1e-3);
    let distance = radius / half_fov.sin() * 1.05;
    let elevation = 25f32.to_radians();
    let eye = centre - forward * (distance * elevation.cos()) + up * (distance * elevation.sin());
    Ok(PinholeCamera { world_from_camera: look_at(&eye, &centre, &up)?, intrinsics })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_builds_opencv_axes() {
        // Y-up world, looking down -Z: camera x = +X, y = -Y, z = -Z.
        let pose = look_at(&Point3::origin(), &Point3::new(0.0, 0.0, -1.0), &Vector3::y()).unwrap();
        let r = pose.rotation.to_rotation_matrix();
        assert!((r * Vector3::x() - Vector3::x()).norm() < 1e-6);
        assert!((r * Vector3::y() + Vector3::y()).norm() < 1e-6);
        assert!((r * Vector3::z() + Vector3::z()).norm() < 1e-6);
    }

    #[test]
    fn degenerate_look_at_is_an_error() {
        assert!(look_at(&Point3::origin(), &Point3::origin(), &Vector3::y()).is_err());
        assert!(look_at(&Point3::origin(), &Point3::new(0.0, 2.0, 0.0), &Vector3::y()).is_err());
    }

    #[test]
    fn pose_matrix_rejects_non_rotations() {
        let mut m = [1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.0, 1.0];
        let pose = pose_from_row_major(&m).unwrap();
        assert_eq!(pose.translation.vector, Vector3::new(1.0, 2.0, 3.0));
        m[0] = 2.0;
        assert!(pose_from_row_major(&m).is_err());
        m[0] = f32::NAN;
        assert!(pose_from_row_major(&m).is_err());
    }

    #[test]
    fn panorama_pixel_direction_round_trips() {
        let pano = PanoramaCamera::paper(Isometry3::identity());
        assert_eq!(pano.view_count(), 3);
        assert_eq!(pano.width(), 360);
        // The centre of the middle view looks along +z.
        let (d, yaw, pitch) = pano.pixel_direction(180.0, 75.0);
        assert!((d - Vector3::z()).norm() < 1e-5, "{d:?}");
        assert!(yaw.abs() < 1e-5 && pitch.abs() < 1e-5);
        for &(u, v) in &[(10.5, 20.5), (200.25, 140.0), (359.5, 1.5), (130.0, 75.0)] {
            let (d, _, _) = pano.pixel_direction(u, v);
            let (u2, v2) = pano.project_direction(&d).unwrap();
            assert!((u - u2).abs() < 1e-3 && (v - v2).abs() < 1e-3, "({u},{v}) -> ({u2},{v2})");
        }
    }
}

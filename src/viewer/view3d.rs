//! The RVE drawn with egui's painter: an orthographic orbit camera about the cell centre
//! (z up, drag to orbit, scroll to zoom), grains back to front (painter's algorithm on the
//! grain centres; spheres as textured quads of one pre-shaded sphere sprite, capsule arms as round-capped strokes, mesh grains
//! as flat-shaded, back-face-culled triangles), the cell's 12 edges and, optionally, the
//! contact force network (width by force). No GPU work of our own: at 1000 spheres this is a
//! few thousand painter shapes a frame.

use egui::{Color32, ColorImage, Pos2, Rect, Sense, Shape, Stroke, TextureId, Vec2, epaint::Mesh};
use glam::{DMat3, DVec3};

use super::worker::Frame;
use crate::dem::BodyShape;

/// The orbit camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Azimuth about z, rad.
    pub yaw: f64,
    /// Elevation above the x-y plane, rad.
    pub pitch: f64,
    /// 1 frames the cell.
    pub zoom: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            yaw: 0.6,
            pitch: 0.35,
            zoom: 1.0,
        }
    }
}

impl Camera {
    /// (right, up, towards the viewer) in world coordinates.
    fn basis(&self) -> (DVec3, DVec3, DVec3) {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let eye = DVec3::new(cp * cy, cp * sy, sp);
        let right = DVec3::new(-sy, cy, 0.0);
        (right, eye.cross(right), eye)
    }
}

/// What to colour the grains by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colouring {
    Uniform,
    /// Fluctuating speed |v'|, over the largest in the frame.
    Speed,
    /// Touching neighbours (grey: a rattler, fewer than 2).
    Contacts,
}

impl Colouring {
    pub const ALL: [Self; 3] = [Self::Uniform, Self::Speed, Self::Contacts];

    pub fn name(&self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::Speed => "fluctuating speed",
            Self::Contacts => "contacts",
        }
    }
}

/// Display options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewOptions {
    pub contacts: bool,
    pub colouring: Colouring,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            contacts: false,
            colouring: Colouring::Uniform,
        }
    }
}

const SAND: Color32 = Color32::from_rgb(214, 178, 120);

/// Blue → green → yellow → red for t in [0, 1].
fn ramp(t: f64) -> Color32 {
    let t = t.clamp(0.0, 1.0) as f32;
    let stops = [
        (0.0, [48.0, 80.0, 200.0]),
        (0.35, [40.0, 180.0, 160.0]),
        (0.65, [235.0, 210.0, 60.0]),
        (1.0, [220.0, 50.0, 40.0]),
    ];
    let k = stops.iter().rposition(|s| s.0 <= t).unwrap_or(0).min(2);
    let (t0, a) = stops[k];
    let (t1, b) = stops[k + 1];
    let u = (t - t0) / (t1 - t0);
    let c = |i: usize| (a[i] + (b[i] - a[i]) * u) as u8;
    Color32::from_rgb(c(0), c(1), c(2))
}

fn shade(c: Color32, f: f32) -> Color32 {
    let m = |v: u8| (v as f32 * f).clamp(0.0, 255.0) as u8;
    Color32::from_rgb(m(c.r()), m(c.g()), m(c.b()))
}

/// Draw counts of the last frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DrawStats {
    pub shapes: usize,
}

enum Prim {
    Disc {
        c: Pos2,
        r: f32,
        colour: Color32,
    },
    Rod {
        a: Pos2,
        b: Pos2,
        r: f32,
        colour: Color32,
    },
    Mesh(Mesh),
}

/// The sphere sprite: a lit white sphere (diffuse and a specular highlight, light from the
/// upper left), anti-aliased edge, premultiplied alpha; tinted per grain by vertex colour.
pub fn sphere_sprite(size: usize) -> ColorImage {
    let light = DVec3::new(-0.4, 0.5, 0.77).normalize();
    let half = DVec3::new(light.x, light.y, light.z + 1.0).normalize();
    let mut pixels = Vec::with_capacity(size * size);
    for j in 0..size {
        for i in 0..size {
            let x = 2.0 * (i as f64 + 0.5) / size as f64 - 1.0;
            let y = 1.0 - 2.0 * (j as f64 + 0.5) / size as f64;
            let r2 = x * x + y * y;
            // Coverage over the last pixel of radius.
            let edge = ((1.0 - r2.sqrt()) * size as f64 / 2.0 + 0.5).clamp(0.0, 1.0);
            if edge <= 0.0 {
                pixels.push(Color32::TRANSPARENT);
                continue;
            }
            let n = DVec3::new(x, y, (1.0 - r2.min(1.0)).sqrt());
            let diffuse = 0.28 + 0.72 * n.dot(light).max(0.0);
            let spec = 0.35 * n.dot(half).max(0.0).powi(40);
            let v = ((diffuse + spec).min(1.0) * edge * 255.0) as u8;
            pixels.push(Color32::from_rgba_premultiplied(
                v,
                v,
                v,
                (edge * 255.0) as u8,
            ));
        }
    }
    ColorImage::new([size, size], pixels)
}

/// Draw `frame` into the space `ui` has left; the camera follows drags and scrolls over it.
/// `sprite` is the texture of [`sphere_sprite`].
pub fn show(
    ui: &mut egui::Ui,
    frame: &Frame,
    camera: &mut Camera,
    options: &ViewOptions,
    sprite: TextureId,
) -> DrawStats {
    let size = ui.available_size().max(Vec2::splat(64.0));
    let (response, painter) = ui.allocate_painter(size, Sense::drag());
    if response.dragged() {
        let d = response.drag_delta();
        camera.yaw -= d.x as f64 * 0.01;
        camera.pitch = (camera.pitch + d.y as f64 * 0.01).clamp(-1.55, 1.55);
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y) as f64;
        camera.zoom = (camera.zoom * (scroll * 0.002).exp()).clamp(0.2, 20.0);
    }
    let rect = response.rect;
    painter.rect_filled(rect, 0.0, Color32::from_gray(24));
    let shapes = scene_shapes(frame, camera, options, rect, sprite);
    let stats = DrawStats {
        shapes: shapes.len(),
    };
    painter.extend(shapes);
    stats
}

/// The painter shapes of `frame` seen by `camera` in `rect`.
pub fn scene_shapes(
    frame: &Frame,
    camera: &Camera,
    options: &ViewOptions,
    rect: Rect,
    sprite: TextureId,
) -> Vec<Shape> {
    let h = frame.cell_h;
    let centre = h * DVec3::splat(0.5);
    let diagonal = (h * DVec3::ONE).length().max(1e-12);
    let (right, up, eye) = camera.basis();
    let scale = camera.zoom * (rect.width().min(rect.height()) as f64) / (1.15 * diagonal);
    let mid = rect.center();
    let project = |p: DVec3| {
        let d = p - centre;
        Pos2::new(
            mid.x + (d.dot(right) * scale) as f32,
            mid.y - (d.dot(up) * scale) as f32,
        )
    };
    // Farther first: depth = distance along −eye.
    let depth = |p: DVec3| -(p - centre).dot(eye);
    let light = (eye + up * 0.6 + right * -0.4).normalize();

    let max_speed = frame
        .grains
        .iter()
        .map(|g| g.speed_ms)
        .fold(0.0f64, f64::max)
        .max(1e-300);
    let mut prims: Vec<(f64, Prim)> = Vec::with_capacity(frame.grains.len() * 2);
    for g in &frame.grains {
        let Some(kind) = frame.kinds.get(g.kind as usize) else {
            continue;
        };
        let colour = match options.colouring {
            Colouring::Uniform => SAND,
            Colouring::Speed => ramp((g.speed_ms / max_speed).sqrt()),
            Colouring::Contacts if g.contacts < 2 => Color32::from_gray(110),
            Colouring::Contacts => ramp((g.contacts as f64 - 2.0) / 10.0),
        };
        let rot = DMat3::from_quat(g.orientation);
        match &kind.shape {
            BodyShape::Sphere { radius_m } => prims.push((
                depth(g.position_m),
                Prim::Disc {
                    c: project(g.position_m),
                    r: (radius_m * scale) as f32,
                    colour,
                },
            )),
            BodyShape::Capsules(caps) => {
                for c in caps {
                    let a = g.position_m + rot * c.a_m;
                    let b = g.position_m + rot * c.b_m;
                    // Shade by how much the arm points at the viewer (foreshortened arms
                    // look like their lit end caps).
                    let axis = (b - a).normalize_or_zero();
                    let lit = 0.65 + 0.35 * (1.0 - axis.dot(light).abs()) as f32;
                    prims.push((
                        depth((a + b) * 0.5),
                        Prim::Rod {
                            a: project(a),
                            b: project(b),
                            r: (c.radius_m * scale) as f32,
                            colour: shade(colour, lit),
                        },
                    ));
                }
            }
            BodyShape::Convex(_) => {
                let mesh = &kind.mesh;
                let mut m = Mesh::default();
                for t in &mesh.triangles {
                    let p = t.map(|i| g.position_m + rot * mesh.vertices[i as usize]);
                    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                    if n.dot(eye) <= 0.0 {
                        continue;
                    }
                    let lit = 0.35 + 0.65 * n.dot(light).max(0.0) as f32;
                    let c = shade(colour, lit);
                    let base = m.vertices.len() as u32;
                    for q in p {
                        m.colored_vertex(project(q), c);
                    }
                    m.add_triangle(base, base + 1, base + 2);
                }
                prims.push((depth(g.position_m), Prim::Mesh(m)));
            }
        }
    }
    prims.sort_by(|a, b| b.0.total_cmp(&a.0));

    let mut shapes = Vec::with_capacity(prims.len() * 3 + 32);
    // The back edges of the cell first, the front ones last.
    let corner = |i: u32| h * DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64);
    let mut edges = Vec::new();
    for i in 0..8u32 {
        for bit in [1u32, 2, 4] {
            if i & bit == 0 {
                edges.push((corner(i), corner(i | bit)));
            }
        }
    }
    let edge_stroke = Stroke::new(1.2, Color32::from_gray(150));
    let (back, front): (Vec<_>, Vec<_>) = edges
        .into_iter()
        .partition(|(a, b)| depth((*a + *b) * 0.5) > 0.0);
    for (a, b) in back {
        shapes.push(Shape::line_segment(
            [project(a), project(b)],
            Stroke::new(1.0, Color32::from_gray(90)),
        ));
    }
    // Consecutive discs share one textured mesh (drawn in order, so still back to front).
    let mut discs = Mesh::with_texture(sprite);
    let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
    for (_, prim) in prims {
        if !matches!(prim, Prim::Disc { .. }) && !discs.is_empty() {
            shapes.push(Shape::mesh(std::mem::replace(
                &mut discs,
                Mesh::with_texture(sprite),
            )));
        }
        match prim {
            Prim::Disc { c, r, colour } => {
                discs.add_rect_with_uv(Rect::from_center_size(c, Vec2::splat(2.0 * r)), uv, colour);
            }
            Prim::Rod { a, b, r, colour } => {
                shapes.push(Shape::line_segment([a, b], Stroke::new(2.0 * r, colour)));
                shapes.push(Shape::circle_filled(a, r, colour));
                shapes.push(Shape::circle_filled(b, r, colour));
            }
            Prim::Mesh(m) => shapes.push(Shape::mesh(m)),
        }
    }
    if !discs.is_empty() {
        shapes.push(Shape::mesh(discs));
    }
    if options.contacts && !frame.contacts.is_empty() {
        let fmax = frame
            .contacts
            .iter()
            .map(|c| c.force_n)
            .fold(0.0f64, f64::max)
            .max(1e-300);
        let r_min = frame
            .kinds
            .iter()
            .map(|k| k.equivalent_radius_m)
            .fold(f64::INFINITY, f64::min);
        let width = (0.6 * r_min * scale) as f32;
        for c in &frame.contacts {
            let t = c.force_n / fmax;
            shapes.push(Shape::line_segment(
                [project(c.xi_m), project(c.xj_m)],
                Stroke::new(
                    (width * t as f32).max(0.5),
                    Color32::from_rgba_unmultiplied(230, 60, 40, 200),
                ),
            ));
        }
    }
    for (a, b) in front {
        shapes.push(Shape::line_segment([project(a), project(b)], edge_stroke));
    }
    // Axis triad in the lower left corner: x red, y green, z blue.
    let origin = rect.left_bottom() + Vec2::new(28.0, -28.0);
    for (axis, colour) in [
        (DVec3::X, Color32::from_rgb(220, 70, 60)),
        (DVec3::Y, Color32::from_rgb(80, 190, 80)),
        (DVec3::Z, Color32::from_rgb(80, 120, 230)),
    ] {
        let tip = origin + Vec2::new(axis.dot(right) as f32, -axis.dot(up) as f32) * 20.0;
        shapes.push(Shape::line_segment([origin, tip], Stroke::new(2.0, colour)));
    }
    shapes
}

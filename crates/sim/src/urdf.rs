//! URDF → [`RobotModel`].
//!
//! The file is read twice: once with roxmltree, to validate its structure and locate every
//! element by line (so that each error names the file, the line and the element), then with
//! urdf-rs for the values.
//!
//! Choices, all documented on [`LoaderOptions`]:
//! - **Fixed joints are merged**: a child attached by a fixed joint becomes part of its
//!   parent's body (inertia combined about the common centre of mass by the parallel-axis
//!   theorem, geometry re-posed) and its frame stays available by name ([`RobotModel::frame`]).
//!   Rapier's multibody cost grows with its links, and a 0-DoF link adds nothing but
//!   constraint work; F/T sensor and tool frames are typical fixed children.
//! - **Locked joints** (chosen by name) are turned into fixed joints at a given position and
//!   merged likewise: the arm's chain is then exactly what the controller drives.
//! - **Mimic joints** are coupled to their leader by a holonomic constraint
//!   (`q = multiplier·q_leader + offset`), or locked with a warning ([`MimicPolicy`]).
//! - Floating, planar and spherical joints are rejected with an error, never ignored.
//! - `<inertial>` origins are applied in full (xyz and rpy: the tensor is rotated).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::{Result, SimError};
use crate::model::{Body, Frame, Geometry, Joint, JointKind, JointRole, RobotModel, Shape};

/// What to do with links that have no `<inertial>`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum MissingInertial {
    /// They contribute no mass. Fine for frames merged into a massive body (tool tips, sensor
    /// frames); a moving body that ends up with no mass at all is an error.
    #[default]
    Massless,
    /// Every link without `<inertial>` is an error.
    Error,
    /// They get this mass \[kg\], as a solid sphere of this radius \[m\] at the link origin.
    Default {
        /// Mass \[kg\], > 0.
        mass: f64,
        /// Radius of the equivalent solid sphere \[m\], > 0.
        radius: f64,
    },
}

/// What to do with `<mimic>` joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MimicPolicy {
    /// Couple them to their leader by a constraint `q = multiplier·q_leader + offset` (default).
    #[default]
    Couple,
    /// Lock them at `multiplier·q_leader,0 + offset` (the leader at 0 or at its locked value),
    /// with a warning.
    Lock,
}

/// Options of the URDF loader; each default is stated on its field.
#[derive(Debug, Clone, PartialEq)]
pub struct LoaderOptions {
    /// Folders searched for `package://NAME/...` references: `DIR/NAME/...`, and `DIR/...` when
    /// `DIR` is itself named `NAME`. The URDF's own folder and its ancestors are always tried
    /// after these. Default: none.
    pub package_paths: Vec<PathBuf>,
    /// World pose of the root link. Default: identity.
    pub base_pose: Isometry3<f64>,
    /// Joints to lock, by name, at the given position \[rad or m\]. Default: none.
    pub locked_joints: Vec<(String, f64)>,
    /// Mimic joints: coupled (default) or locked.
    pub mimic: MimicPolicy,
    /// Links without `<inertial>`: massless (default), an error, or a small default.
    pub missing_inertial: MissingInertial,
    /// Load mesh files (visual and collision). Default: true. When false, mesh references
    /// are still resolved and checked for existence, but not read.
    pub load_meshes: bool,
    /// Lower bound \[kg\] on the mass of every moving body (after fixed joints are merged),
    /// as MuJoCo's `boundmass`: a lighter body gets this mass, with a warning. Default: none,
    /// a massless moving body is an error.
    pub min_link_mass: Option<f64>,
    /// Lower bound \[kg·m²\] on the principal moments of inertia of every moving body, as
    /// MuJoCo's `boundinertia`: smaller moments are raised to it (about the same axes), with a
    /// warning. Default: none, a singular inertia is an error.
    pub min_link_inertia: Option<f64>,
}

impl Default for LoaderOptions {
    fn default() -> Self {
        Self {
            package_paths: Vec::new(),
            base_pose: Isometry3::identity(),
            locked_joints: Vec::new(),
            mimic: MimicPolicy::Couple,
            missing_inertial: MissingInertial::Massless,
            load_meshes: true,
            min_link_mass: None,
            min_link_inertia: None,
        }
    }
}

/// Loads a URDF file.
pub fn load_file(path: &Path, options: &LoaderOptions) -> Result<RobotModel> {
    let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_str(&text, path, options)
}

/// Loads a URDF from text; `source` names it in errors and anchors relative mesh paths.
pub fn load_str(text: &str, source: &Path, options: &LoaderOptions) -> Result<RobotModel> {
    let scan = Scan::new(text, source)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| SimError::Urdf {
        file: source.to_path_buf(),
        line: None,
        element: "robot".into(),
        message: e.to_string(),
    })?;
    Builder {
        source,
        options,
        scan: &scan,
        robot: &robot,
        warnings: Vec::new(),
    }
    .build()
}

/// The two kinds of named URDF elements.
#[derive(Clone, Copy)]
enum Element {
    Link,
    Joint,
}

/// What the structural pass found: element lines, `<inertial>` and `<limit>` presence, the
/// tree.
struct Scan {
    file: PathBuf,
    link_line: HashMap<String, u32>,
    joint_line: HashMap<String, u32>,
    has_inertial: HashMap<String, bool>,
    has_limit: HashMap<String, bool>,
    root: String,
}

impl Scan {
    fn err(&self, line: Option<u32>, element: String, message: impl Into<String>) -> SimError {
        SimError::Urdf {
            file: self.file.clone(),
            line,
            element,
            message: message.into(),
        }
    }

    fn link_err(&self, link: &str, message: impl Into<String>) -> SimError {
        self.err(
            self.link_line.get(link).copied(),
            format!("link '{link}'"),
            message,
        )
    }

    fn joint_err(&self, joint: &str, message: impl Into<String>) -> SimError {
        self.err(
            self.joint_line.get(joint).copied(),
            format!("joint '{joint}'"),
            message,
        )
    }

    /// Reads the `name` of a `<link>` or `<joint>` and records its line; a missing or
    /// repeated name is an error.
    fn register<'d>(
        &mut self,
        node: roxmltree::Node<'d, '_>,
        line: u32,
        kind: Element,
    ) -> Result<&'d str> {
        let tag = match kind {
            Element::Link => "link",
            Element::Joint => "joint",
        };
        let Some(name) = node.attribute("name") else {
            return Err(self.err(Some(line), format!("<{tag}>"), "missing attribute `name`"));
        };
        let lines = match kind {
            Element::Link => &mut self.link_line,
            Element::Joint => &mut self.joint_line,
        };
        if lines.insert(name.to_string(), line).is_some() {
            return Err(self.err(Some(line), format!("{tag} '{name}'"), "defined twice"));
        }
        Ok(name)
    }

    fn new(text: &str, file: &Path) -> Result<Self> {
        let file = file.to_path_buf();
        let doc = roxmltree::Document::parse(text).map_err(|e| SimError::Urdf {
            file: file.clone(),
            line: Some(e.pos().row),
            element: "XML".into(),
            message: format!("malformed XML: {e}"),
        })?;
        let mut scan = Scan {
            file,
            link_line: HashMap::new(),
            joint_line: HashMap::new(),
            has_inertial: HashMap::new(),
            has_limit: HashMap::new(),
            root: String::new(),
        };
        let robot = doc.root_element();
        let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
        if robot.tag_name().name() != "robot" {
            return Err(scan.err(
                Some(line(robot)),
                format!("<{}>", robot.tag_name().name()),
                "the root element must be <robot>",
            ));
        }
        let links = scan.links(&doc)?;
        let parent_of = scan.joints(&doc)?;
        scan.tree(&links, &parent_of, line(robot))?;
        Ok(scan)
    }

    /// Registers every `<link>` and checks its `<inertial>`; the link names in file order.
    fn links(&mut self, doc: &roxmltree::Document) -> Result<Vec<String>> {
        let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
        let robot = doc.root_element();
        let mut links = Vec::new();
        for link in robot.children().filter(|n| n.has_tag_name("link")) {
            let name = self.register(link, line(link), Element::Link)?;
            links.push(name.to_string());
            let inertial = link.children().find(|n| n.has_tag_name("inertial"));
            self.has_inertial
                .insert(name.to_string(), inertial.is_some());
            if let Some(inertial) = inertial {
                self.check_inertial(name, inertial)?;
            }
        }
        Ok(links)
    }

    /// Checks a link's `<inertial>`: a finite, non-negative `<mass value>` and an `<inertia>`.
    fn check_inertial(&self, name: &str, inertial: roxmltree::Node) -> Result<()> {
        let mass = inertial
            .children()
            .find(|n| n.has_tag_name("mass"))
            .and_then(|m| m.attribute("value"));
        match mass.map(str::trim).map(str::parse::<f64>) {
            None => return Err(self.link_err(name, "<inertial> without <mass value>")),
            Some(Err(_)) => {
                return Err(self.link_err(
                    name,
                    format!("<mass value=\"{}\"> is not a number", mass.unwrap_or("")),
                ));
            }
            // Zero is how robot packages mark frame links and fixed bases: such a link
            // adds no mass (a moving body still needs mass from its merged links).
            Some(Ok(m)) if !(m.is_finite() && m >= 0.0) => {
                return Err(self.link_err(
                    name,
                    format!("negative or non-finite mass {m} kg in <inertial> (must be >= 0)"),
                ));
            }
            Some(Ok(_)) => {}
        }
        if !inertial.children().any(|n| n.has_tag_name("inertia")) {
            return Err(self.link_err(name, "<inertial> without <inertia>"));
        }
        Ok(())
    }

    /// Registers every `<joint>` and checks its type, limits, links and mimic leader; each
    /// child link's (joint, parent link).
    fn joints(&mut self, doc: &roxmltree::Document) -> Result<HashMap<String, (String, String)>> {
        let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
        let robot = doc.root_element();
        let mut parent_of: HashMap<String, (String, String)> = HashMap::new(); // child → (joint, parent)
        let mut joint_names = Vec::new();
        let mut mimics = Vec::new();
        for joint in robot.children().filter(|n| n.has_tag_name("joint")) {
            let name = self.register(joint, line(joint), Element::Joint)?;
            joint_names.push(name.to_string());
            let kind = joint.attribute("type").unwrap_or("");
            match kind {
                "revolute" | "continuous" | "prismatic" | "fixed" => {}
                "floating" | "planar" | "spherical" => {
                    return Err(self.joint_err(
                        name,
                        format!("type '{kind}' is not supported (supported: revolute, continuous, prismatic, fixed)"),
                    ));
                }
                "" => return Err(self.joint_err(name, "missing attribute `type`")),
                other => {
                    return Err(self.joint_err(
                        name,
                        format!("unknown joint type '{other}' (expected revolute, continuous, prismatic or fixed)"),
                    ));
                }
            }
            let has_limit = joint.children().any(|n| n.has_tag_name("limit"));
            if (kind == "revolute" || kind == "prismatic") && !has_limit {
                return Err(self.joint_err(
                    name,
                    format!("a {kind} joint needs <limit lower upper effort velocity>"),
                ));
            }
            self.has_limit.insert(name.to_string(), has_limit);
            let link_attr = |tag: &str| {
                joint
                    .children()
                    .find(|n| n.has_tag_name(tag))
                    .and_then(|n| n.attribute("link"))
                    .map(str::to_string)
            };
            let (Some(parent), Some(child)) = (link_attr("parent"), link_attr("child")) else {
                return Err(self.joint_err(name, "needs <parent link> and <child link>"));
            };
            for l in [&parent, &child] {
                if !self.link_line.contains_key(l) {
                    return Err(
                        self.joint_err(name, format!("refers to link '{l}', which is not defined"))
                    );
                }
            }
            if parent == child {
                return Err(self.joint_err(
                    name,
                    format!("connects link '{parent}' to itself (a joint loop)"),
                ));
            }
            if let Some((other, _)) = parent_of.get(&child) {
                return Err(self.joint_err(
                    name,
                    format!("link '{child}' is already the child of joint '{other}': a link has one parent (a joint loop)"),
                ));
            }
            parent_of.insert(child.clone(), (name.to_string(), parent.clone()));
            if let Some(m) = joint.children().find(|n| n.has_tag_name("mimic")) {
                mimics.push((
                    name.to_string(),
                    m.attribute("joint").unwrap_or("").to_string(),
                ));
            }
        }
        for (joint, leader) in &mimics {
            if !joint_names.contains(leader) {
                return Err(
                    self.joint_err(joint, format!("<mimic joint=\"{leader}\">: no such joint"))
                );
            }
        }
        Ok(parent_of)
    }

    /// Checks that the links form one tree (one root, no loop) and records its root.
    fn tree(
        &mut self,
        links: &[String],
        parent_of: &HashMap<String, (String, String)>,
        robot_line: u32,
    ) -> Result<()> {
        let roots: Vec<&String> = links
            .iter()
            .filter(|l| !parent_of.contains_key(*l))
            .collect();
        match roots.as_slice() {
            [] if links.is_empty() => {
                return Err(self.err(Some(robot_line), "robot".into(), "no <link>"));
            }
            [] => {
                return Err(self.err(
                    Some(robot_line),
                    "robot".into(),
                    "every link has a parent: the joints form a loop",
                ));
            }
            [root] => self.root = (*root).clone(),
            [a, b, ..] => {
                return Err(self.link_err(
                    b,
                    format!("has no parent joint, and neither has link '{a}': the robot must be one tree"),
                ));
            }
        }
        // Every link must reach the root by following parents (else a loop off the tree).
        for l in links {
            let mut seen = 0;
            let mut cur = l.clone();
            while let Some((_, p)) = parent_of.get(&cur) {
                cur = p.clone();
                seen += 1;
                if seen > links.len() {
                    return Err(
                        self.link_err(l, "is on a joint loop (its parents never reach the root)")
                    );
                }
            }
        }
        Ok(())
    }
}

struct Builder<'a> {
    source: &'a Path,
    options: &'a LoaderOptions,
    scan: &'a Scan,
    robot: &'a urdf_rs::Robot,
    warnings: Vec<String>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

/// A link's mass properties in some frame: mass, centre of mass, inertia about the COM.
#[derive(Clone, Copy)]
struct MassProps {
    mass: f64,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
}

impl MassProps {
    fn zero() -> Self {
        Self {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// Expressed in a frame in which the current frame has pose `t`.
    fn transformed(&self, t: &Isometry3<f64>) -> Self {
        let r = t.rotation.to_rotation_matrix();
        Self {
            mass: self.mass,
            com: (t * nalgebra::Point3::from(self.com)).coords,
            inertia: r.matrix() * self.inertia * r.matrix().transpose(),
        }
    }

    /// Combines two bodies about their common centre of mass (parallel-axis theorem).
    fn combined(&self, other: &Self) -> Self {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            return Self::zero();
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |p: &Self| {
            let d = p.com - com;
            p.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * p.mass
        };
        Self {
            mass,
            com,
            inertia: shift(self) + shift(other),
        }
    }
}

/// Checks that an inertia tensor is symmetric positive semi-definite and satisfies the
/// triangle inequality of its principal moments, to 1e-9 relative of its trace.
fn check_inertia(i: &Matrix3<f64>) -> std::result::Result<(), String> {
    if !i.iter().all(|v| v.is_finite()) {
        return Err("the inertia tensor has a non-finite entry".into());
    }
    let tol = 1e-9 * i.trace().abs().max(f64::MIN_POSITIVE);
    let eig = i.symmetric_eigenvalues();
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    if a < -tol || b < -tol || c < -tol {
        return Err(format!(
            "the inertia tensor is not positive semi-definite (principal moments {a:e}, {b:e}, {c:e})"
        ));
    }
    if a + b < c - tol || a + c < b - tol || b + c < a - tol {
        return Err(format!(
            "the principal moments {a:e}, {b:e}, {c:e} violate the triangle inequality (no physical body has them)"
        ));
    }
    Ok(())
}

/// A body with no link, mass or geometry yet (filled in as its links are visited).
fn empty_body(name: String, parent_joint: Option<usize>) -> Body {
    Body {
        name,
        links: vec![],
        mass: 0.0,
        com: Vector3::zeros(),
        inertia: Matrix3::zeros(),
        visuals: vec![],
        collisions: vec![],
        parent_joint,
    }
}

impl Builder<'_> {
    fn link_mass(&mut self, link: &urdf_rs::Link) -> Result<MassProps> {
        if !self
            .scan
            .has_inertial
            .get(&link.name)
            .copied()
            .unwrap_or(false)
        {
            return match self.options.missing_inertial {
                MissingInertial::Massless => Ok(MassProps::zero()),
                MissingInertial::Error => Err(self.scan.link_err(
                    &link.name,
                    "has no <inertial> (LoaderOptions::missing_inertial = Error)",
                )),
                MissingInertial::Default { mass, radius } => {
                    if !(mass > 0.0 && radius > 0.0 && mass.is_finite() && radius.is_finite()) {
                        return Err(crate::error::invalid(
                            "missing_inertial",
                            "mass and radius must be finite and > 0",
                        ));
                    }
                    self.warnings
                        .push(format!("link '{}' has no <inertial>: given {mass} kg (solid sphere of radius {radius} m)", link.name));
                    Ok(MassProps {
                        mass,
                        com: Vector3::zeros(),
                        inertia: Matrix3::identity() * (0.4 * mass * radius * radius),
                    })
                }
            };
        }
        let inertial = &link.inertial;
        let t = pose(&inertial.origin);
        let ii = &inertial.inertia;
        let local = Matrix3::new(
            ii.ixx, ii.ixy, ii.ixz, ii.ixy, ii.iyy, ii.iyz, ii.ixz, ii.iyz, ii.izz,
        );
        check_inertia(&local).map_err(|m| self.scan.link_err(&link.name, m))?;
        Ok(MassProps {
            mass: inertial.mass.value,
            com: Vector3::zeros(),
            inertia: local,
        }
        .transformed(&t))
    }

    fn resolve_mesh(&self, link: &str, reference: &str) -> Result<PathBuf> {
        let base = self.source.parent().unwrap_or(Path::new("."));
        let mut tried = Vec::new();
        let candidates: Vec<PathBuf> = if let Some(rest) = reference.strip_prefix("package://") {
            let (pkg, rel) = rest.split_once('/').unwrap_or((rest, ""));
            let mut dirs: Vec<PathBuf> = self.options.package_paths.clone();
            dirs.extend(base.ancestors().map(Path::to_path_buf));
            let mut c = Vec::new();
            for d in dirs {
                c.push(d.join(pkg).join(rel));
                if d.file_name().is_some_and(|n| n == pkg) {
                    c.push(d.join(rel));
                }
            }
            c
        } else if let Some(abs) = reference.strip_prefix("file://") {
            vec![PathBuf::from(abs)]
        } else {
            vec![base.join(reference)]
        };
        for c in candidates {
            if c.is_file() {
                return Ok(c);
            }
            tried.push(c.display().to_string());
        }
        Err(SimError::Mesh {
            file: self.source.to_path_buf(),
            link: link.into(),
            reference: reference.into(),
            message: format!("file not found (tried: {})", tried.join(", ")),
        })
    }

    fn geometry(&self, link: &str, g: &urdf_rs::Geometry) -> Result<Geometry> {
        let bad = |what: &str| {
            self.scan
                .link_err(link, format!("{what} must be finite and > 0"))
        };
        let pos = |v: f64| v.is_finite() && v > 0.0;
        Ok(match g {
            urdf_rs::Geometry::Box { size } => {
                if !size.0.iter().all(|&v| pos(v)) {
                    return Err(bad("<box size>"));
                }
                Geometry::Box {
                    size: Vector3::from(size.0),
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length }
            | urdf_rs::Geometry::Capsule { radius, length } => {
                if !pos(*radius) || !pos(*length) {
                    return Err(bad("cylinder radius and length"));
                }
                Geometry::Cylinder {
                    radius: *radius,
                    length: *length,
                }
            }
            urdf_rs::Geometry::Sphere { radius } => {
                if !pos(*radius) {
                    return Err(bad("<sphere radius>"));
                }
                Geometry::Sphere { radius: *radius }
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let path = self.resolve_mesh(link, filename)?;
                let scale = Vector3::from(scale.as_ref().map_or([1.0; 3], |s| s.0));
                if !scale.iter().all(|v| v.is_finite() && *v != 0.0) {
                    return Err(self.scan.link_err(
                        link,
                        format!("mesh '{filename}': scale must be finite and non-zero"),
                    ));
                }
                let (vertices, triangles) = if self.options.load_meshes {
                    crate::mesh::load(&path, &scale).map_err(|message| SimError::Mesh {
                        file: self.source.to_path_buf(),
                        link: link.into(),
                        reference: filename.clone(),
                        message: format!("{}: {message}", path.display()),
                    })?
                } else {
                    (Vec::new(), Vec::new())
                };
                Geometry::Mesh {
                    reference: filename.clone(),
                    path,
                    scale,
                    vertices,
                    triangles,
                }
            }
        })
    }

    fn build(mut self) -> Result<RobotModel> {
        let robot = self.robot;
        let joints: HashMap<&str, &urdf_rs::Joint> =
            robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
        let mut locked = self.locked_joints(&joints)?;
        let mimic = self.mimics(&joints, &mut locked)?;
        let Tree {
            mut bodies,
            body_mass,
            joints: mut model_joints,
            mut frames,
        } = self.tree(&locked)?;
        // Bodies were created parents-first (a child body is pushed when its parent link is
        // expanded), so indices are topological.
        let dof_joints = self.assign_dofs(&mut model_joints, &mimic)?;
        self.mass_properties(&mut bodies, &body_mass)?;
        frames.sort_by_key(|f| {
            self.scan
                .link_line
                .get(&f.name)
                .copied()
                .unwrap_or(u32::MAX)
        });
        Ok(RobotModel {
            name: robot.name.clone(),
            source: self.source.to_path_buf(),
            base_pose: self.options.base_pose,
            bodies,
            joints: model_joints,
            frames,
            dof_joints,
            warnings: self.warnings,
        })
    }

    /// The locked joints: each names a movable joint and gives a finite position.
    fn locked_joints(
        &self,
        joints: &HashMap<&str, &urdf_rs::Joint>,
    ) -> Result<HashMap<String, f64>> {
        // Locked joints: by name, movable, finite position.
        let mut locked: HashMap<String, f64> = HashMap::new();
        for (name, value) in &self.options.locked_joints {
            let Some(j) = joints.get(name.as_str()) else {
                return Err(crate::error::invalid(
                    "locked_joints",
                    format!("no joint named '{name}' in {}", self.source.display()),
                ));
            };
            if j.joint_type == urdf_rs::JointType::Fixed {
                return Err(crate::error::invalid(
                    "locked_joints",
                    format!("joint '{name}' is fixed already"),
                ));
            }
            if !value.is_finite() {
                return Err(crate::error::invalid(
                    "locked_joints",
                    format!("position of '{name}' must be finite"),
                ));
            }
            locked.insert(name.clone(), *value);
        }
        Ok(locked)
    }

    /// Mimic joints, their chains resolved to an actuated leader: follower → (leader,
    /// multiplier, offset). A follower whose leader does not move (or every follower, with
    /// [`MimicPolicy::Lock`]) is locked instead, in `locked`.
    fn mimics(
        &mut self,
        joints: &HashMap<&str, &urdf_rs::Joint>,
        locked: &mut HashMap<String, f64>,
    ) -> Result<HashMap<String, (String, f64, f64)>> {
        let robot = self.robot;
        // Mimic joints: resolve chains to an actuated leader; lock where required.
        let mut mimic: HashMap<String, (String, f64, f64)> = HashMap::new(); // follower → (leader, mult, offset)
        for j in &robot.joints {
            if let Some(m) = &j.mimic {
                let (mut leader, mut mult, mut off) = (
                    m.joint.clone(),
                    m.multiplier.unwrap_or(1.0),
                    m.offset.unwrap_or(0.0),
                );
                let mut hops = 0;
                while let Some(lm) = joints.get(leader.as_str()).and_then(|l| l.mimic.as_ref()) {
                    // q = mult·(m2·q2 + o2) + off
                    off += mult * lm.offset.unwrap_or(0.0);
                    mult *= lm.multiplier.unwrap_or(1.0);
                    leader = lm.joint.clone();
                    hops += 1;
                    if hops > robot.joints.len() {
                        return Err(self
                            .scan
                            .joint_err(&j.name, "<mimic> references form a cycle"));
                    }
                }
                if !(mult.is_finite() && off.is_finite()) {
                    return Err(self
                        .scan
                        .joint_err(&j.name, "<mimic> multiplier and offset must be finite"));
                }
                let leader_fixed = joints
                    .get(leader.as_str())
                    .is_none_or(|l| l.joint_type == urdf_rs::JointType::Fixed);
                let leader_locked = locked.get(&leader).copied();
                if leader_fixed
                    || leader_locked.is_some()
                    || self.options.mimic == MimicPolicy::Lock
                {
                    let value = mult * leader_locked.unwrap_or(0.0) + off;
                    locked.entry(j.name.clone()).or_insert(value);
                    self.warnings.push(format!(
                        "mimic joint '{}' locked at {value} (leader '{leader}' {})",
                        j.name,
                        if leader_fixed || leader_locked.is_some() {
                            "does not move"
                        } else {
                            "at 0; MimicPolicy::Lock"
                        }
                    ));
                } else {
                    mimic.insert(j.name.clone(), (leader, mult, off));
                }
            }
        }

        Ok(mimic)
    }

    /// The bodies (links merged across fixed and locked joints), their summed mass
    /// properties, the movable joints and every link's frame, depth-first in document order.
    fn tree(&mut self, locked: &HashMap<String, f64>) -> Result<Tree> {
        let robot = self.robot;
        let links: HashMap<&str, &urdf_rs::Link> =
            robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let materials: HashMap<&str, [f64; 4]> = robot
            .materials
            .iter()
            .filter_map(|m| m.color.as_ref().map(|c| (m.name.as_str(), c.rgba.0)))
            .collect();
        // Children of each link, in document order.
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }

        let mut tree = Tree::default();
        let root = self.scan.root.clone();
        // Depth-first, document order: (link, body, pose of the link in the body frame).
        let mut stack: Vec<(String, usize, Isometry3<f64>)> =
            vec![(root.clone(), 0, Isometry3::identity())];
        tree.bodies.push(empty_body(root.clone(), None));
        tree.body_mass.push(MassProps::zero());
        while let Some((link_name, body, t)) = stack.pop() {
            let link = links[link_name.as_str()];
            tree.bodies[body].links.push(link_name.clone());
            let mp = self.link_mass(link)?.transformed(&t);
            tree.frames.push(Frame {
                name: link_name.clone(),
                body,
                pose: t,
                parent: robot
                    .joints
                    .iter()
                    .find(|j| j.child.link == link_name)
                    .map(|j| j.parent.link.clone()),
                mass: mp.mass,
                com: mp.com,
                inertia: mp.inertia,
            });
            tree.body_mass[body] = tree.body_mass[body].combined(&mp);
            for v in &link.visual {
                let rgba = v.material.as_ref().and_then(|m| {
                    m.color
                        .as_ref()
                        .map(|c| c.rgba.0)
                        .or_else(|| materials.get(m.name.as_str()).copied())
                });
                let geometry = self.geometry(&link_name, &v.geometry)?;
                tree.bodies[body].visuals.push(Shape {
                    link: link_name.clone(),
                    pose: t * pose(&v.origin),
                    geometry,
                    rgba,
                });
            }
            for c in &link.collision {
                let geometry = self.geometry(&link_name, &c.geometry)?;
                tree.bodies[body].collisions.push(Shape {
                    link: link_name.clone(),
                    pose: t * pose(&c.origin),
                    geometry,
                    rgba: None,
                });
            }
            // Children in document order; pushed in reverse below so that they pop in order.
            let kids = children
                .get(link_name.as_str())
                .cloned()
                .unwrap_or_default();
            let mut next: Vec<(String, usize, Isometry3<f64>)> = Vec::new();
            for j in &kids {
                self.child_joint(j, body, &t, locked, &mut tree, &mut next)?;
            }
            stack.extend(next.into_iter().rev());
        }
        Ok(tree)
    }

    /// Expands joint `j` of the link at pose `t` in `body`: a fixed or locked joint merges
    /// its child into `body`, a movable one starts a new body; the child goes onto `next`.
    fn child_joint(
        &mut self,
        j: &urdf_rs::Joint,
        body: usize,
        t: &Isometry3<f64>,
        locked: &HashMap<String, f64>,
        tree: &mut Tree,
        next: &mut Vec<(String, usize, Isometry3<f64>)>,
    ) -> Result<()> {
        let origin = pose(&j.origin);
        let axis_raw = Vector3::from(j.axis.xyz.0);
        let movable = j.joint_type != urdf_rs::JointType::Fixed;
        let axis = if movable {
            if !(axis_raw.iter().all(|v| v.is_finite()) && axis_raw.norm() > 1e-12) {
                return Err(self
                    .scan
                    .joint_err(&j.name, "<axis xyz> must be a non-zero, finite vector"));
            }
            Unit::new_normalize(axis_raw)
        } else {
            Vector3::x_axis()
        };
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            _ => JointKind::Revolute, // fixed: unused
        };
        let child = j.child.link.clone();
        if !movable || locked.contains_key(&j.name) {
            let value = locked.get(&j.name).copied().unwrap_or(0.0);
            let motion = if movable {
                crate::model::joint_motion(kind, &axis, value)
            } else {
                Isometry3::identity()
            };
            next.push((child, body, t * origin * motion));
            return Ok(());
        }
        let (lower, upper) = match kind {
            JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
            _ => (j.limit.lower, j.limit.upper),
        };
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return Err(self.scan.joint_err(
                &j.name,
                format!("<limit lower=\"{lower}\" upper=\"{upper}\">: lower must not exceed upper"),
            ));
        }
        let has_limit = self.scan.has_limit.get(&j.name).copied().unwrap_or(false);
        let effort = j.limit.effort;
        let effort_limit = if has_limit && effort.is_finite() && effort > 0.0 {
            effort
        } else {
            self.warnings.push(format!(
                "joint '{}' has no positive effort limit: its motor is unlimited",
                j.name
            ));
            f64::INFINITY
        };
        let velocity = j.limit.velocity;
        let velocity_limit = if has_limit && velocity.is_finite() && velocity > 0.0 {
            velocity
        } else {
            f64::INFINITY
        };
        let new_body = tree.bodies.len();
        tree.bodies
            .push(empty_body(child.clone(), Some(tree.joints.len())));
        tree.body_mass.push(MassProps::zero());
        tree.joints.push(Joint {
            name: j.name.clone(),
            kind,
            parent: body,
            child: new_body,
            origin: t * origin,
            axis,
            lower,
            upper,
            velocity_limit,
            effort_limit,
            role: JointRole::Actuated { dof: usize::MAX },
        });
        next.push((child, new_body, Isometry3::identity()));
        Ok(())
    }

    /// Numbers the generalized coordinates (actuated joints in order) and links each mimic
    /// joint to its leader; the joint of each dof.
    fn assign_dofs(
        &self,
        joints: &mut [Joint],
        mimic: &HashMap<String, (String, f64, f64)>,
    ) -> Result<Vec<usize>> {
        // Generalized coordinates and mimic roles.
        let mut dof_joints = Vec::new();
        let index: HashMap<String, usize> = joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.clone(), i))
            .collect();
        for (i, joint) in joints.iter_mut().enumerate() {
            if !mimic.contains_key(&joint.name) {
                joint.role = JointRole::Actuated {
                    dof: dof_joints.len(),
                };
                dof_joints.push(i);
            }
        }
        for j in joints.iter_mut() {
            if let Some((leader, multiplier, offset)) = mimic.get(&j.name) {
                let Some(&l) = index.get(leader) else {
                    return Err(self.scan.joint_err(
                        &j.name,
                        format!("<mimic> leader '{leader}' is not a movable joint"),
                    ));
                };
                j.role = JointRole::Mimic {
                    leader: l,
                    multiplier: *multiplier,
                    offset: *offset,
                };
            }
        }

        Ok(dof_joints)
    }

    /// Sets each body's mass properties and checks them: every moving body needs mass and a
    /// non-singular inertia; the fixed root's are ignored (no simulator needs them). Bounds,
    /// where set, raise what is short.
    fn mass_properties(&mut self, bodies: &mut [Body], body_mass: &[MassProps]) -> Result<()> {
        // Mass properties: every moving body needs mass and a non-singular inertia; the fixed
        // root's are ignored (no simulator needs them). Bounds, where set, raise what is short.
        for bound in [self.options.min_link_mass, self.options.min_link_inertia]
            .into_iter()
            .flatten()
        {
            if !(bound.is_finite() && bound > 0.0) {
                return Err(crate::error::invalid(
                    "min_link_mass / min_link_inertia",
                    format!("must be finite and > 0, got {bound}"),
                ));
            }
        }
        for (i, (body, mp)) in bodies.iter_mut().zip(body_mass).enumerate() {
            body.mass = mp.mass;
            body.com = mp.com;
            body.inertia = mp.inertia;
            if i == 0 {
                continue;
            }
            if let Some(b) = self.options.min_link_mass
                && body.mass < b
            {
                self.warnings.push(format!(
                    "body '{}' (links {:?}): mass {:e} kg raised to min_link_mass = {b} kg",
                    body.name, body.links, body.mass
                ));
                body.mass = b;
            }
            if body.mass.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                return Err(self.scan.link_err(
                    &body.name,
                    format!(
                        "moves (child of a movable joint) but has no mass: its links {:?} have zero or no <inertial>; give one of them a mass, or set a lower bound ([robot] min_link_mass in a scenario, --min-link-mass for `forcetrack robot`, LoaderOptions::min_link_mass)",
                        body.links
                    ),
                ));
            }
            if let Some(b) = self.options.min_link_inertia {
                let eig = body.inertia.symmetric_eigen();
                if eig.eigenvalues.iter().any(|&l| l < b) {
                    let raised = eig.eigenvalues.map(|l| if l >= b { l } else { b });
                    self.warnings.push(format!(
                        "body '{}' (links {:?}): principal moments {:?} kg·m² raised to min_link_inertia = {b} kg·m²",
                        body.name,
                        body.links,
                        eig.eigenvalues.as_slice()
                    ));
                    body.inertia = eig.eigenvectors
                        * Matrix3::from_diagonal(&raised)
                        * eig.eigenvectors.transpose();
                }
            }
            let min_moment = body.inertia.symmetric_eigenvalues().min();
            if min_moment.is_nan()
                || min_moment <= 1e-12 * body.inertia.trace()
                || body.inertia.trace() <= 0.0
            {
                return Err(self.scan.link_err(
                    &body.name,
                    format!("moves but its inertia tensor is singular (smallest principal moment {min_moment:e} kg·m²); fix its links' <inertia>, or set a lower bound ([robot] min_link_inertia in a scenario, --min-link-inertia for `forcetrack robot`)"),
                ));
            }
        }
        Ok(())
    }
}

/// What [`Builder::tree`] builds.
#[derive(Default)]
struct Tree {
    bodies: Vec<Body>,
    body_mass: Vec<MassProps>,
    joints: Vec<Joint>,
    frames: Vec<Frame>,
}

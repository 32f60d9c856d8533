//! STEP (ISO 10303-21, AP214 "automotive_design") of a fitted shape: per face one ADVANCED_FACE
//! on its B_SPLINE_SURFACE_WITH_KNOTS, bounded by its four boundary curves, in an OPEN_SHELL of a
//! SHELL_BASED_SURFACE_MODEL, with the product structure CAD systems need to import it.
//!
//! The surface carries the fit's exact degrees, knots (as distinct values and multiplicities)
//! and poles, in the caller's coordinates, declared as millimetres: CAD systems take the
//! numbers as they are. The four edges are the surface's own isoparametric boundaries
//! (v = 0, u = 1, v = 1, u = 0), which are B-spline curves with the first and last rows and
//! columns of poles, so edge and face agree exactly.

use crate::fit::{KnotVector, Surface};
use crate::shape::Shape;
use std::fmt::Write;

/// The STEP file of `shape` (caller's coordinates), named `name` in its header: each face an
/// ADVANCED_FACE of the one OPEN_SHELL.
pub fn write(shape: &Shape, name: &str) -> String {
    let mut w = Writer {
        out: String::new(),
        next: 1,
    };

    let context = w.entity("APPLICATION_CONTEXT('automotive_design')");
    w.entity(&format!(
        "APPLICATION_PROTOCOL_DEFINITION('international standard','automotive_design',2000,#{context})"
    ));
    let product_context = w.entity(&format!("PRODUCT_CONTEXT('',#{context},'mechanical')"));
    let product = w.entity(&format!(
        "PRODUCT('{0}','{0}','fitted by {1}',(#{product_context}))",
        step_string(name),
        super::GENERATOR
    ));
    let formation = w.entity(&format!("PRODUCT_DEFINITION_FORMATION('','',#{product})"));
    let definition_context = w.entity(&format!(
        "PRODUCT_DEFINITION_CONTEXT('part definition',#{context},'design')"
    ));
    let definition = w.entity(&format!(
        "PRODUCT_DEFINITION('design','',#{formation},#{definition_context})"
    ));
    let definition_shape = w.entity(&format!("PRODUCT_DEFINITION_SHAPE('','',#{definition})"));
    let length = w.entity("(LENGTH_UNIT()NAMED_UNIT(*)SI_UNIT(.MILLI.,.METRE.))");
    let angle = w.entity("(NAMED_UNIT(*)PLANE_ANGLE_UNIT()SI_UNIT($,.RADIAN.))");
    let solid = w.entity("(NAMED_UNIT(*)SI_UNIT($,.STERADIAN.)SOLID_ANGLE_UNIT())");
    let uncertainty = w.entity(&format!(
        "UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.E-07),#{length},'distance_accuracy_value','confusion accuracy')"
    ));
    let geometric_context = w.entity(&format!(
        "(GEOMETRIC_REPRESENTATION_CONTEXT(3)GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT((#{uncertainty}))GLOBAL_UNIT_ASSIGNED_CONTEXT((#{length},#{angle},#{solid}))REPRESENTATION_CONTEXT('',''))"
    ));

    let faces: Vec<usize> = shape.surfaces().map(|s| face(&mut w, s)).collect();
    let shell = w.entity(&format!("OPEN_SHELL('',({}))", refs(faces)));
    let model = w.entity(&format!("SHELL_BASED_SURFACE_MODEL('',(#{shell}))"));
    let origin = w.entity("CARTESIAN_POINT('',(0.,0.,0.))");
    let z = w.entity("DIRECTION('',(0.,0.,1.))");
    let x = w.entity("DIRECTION('',(1.,0.,0.))");
    let placement = w.entity(&format!("AXIS2_PLACEMENT_3D('',#{origin},#{z},#{x})"));
    let representation = w.entity(&format!(
        "MANIFOLD_SURFACE_SHAPE_REPRESENTATION('{}',(#{model},#{placement}),#{geometric_context})",
        step_string(name)
    ));
    w.entity(&format!(
        "SHAPE_DEFINITION_REPRESENTATION(#{definition_shape},#{representation})"
    ));

    let mut file = String::new();
    file.push_str("ISO-10303-21;\nHEADER;\n");
    let _ = writeln!(
        file,
        "FILE_DESCRIPTION(('tensor-product B-spline surface fitted by {}'),'2;1');",
        super::GENERATOR
    );
    let _ = writeln!(
        file,
        "FILE_NAME('{}','{}',(''),(''),'{g}','{g}','');",
        step_string(name),
        super::timestamp(),
        g = super::GENERATOR
    );
    file.push_str(
        "FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));\nENDSEC;\nDATA;\n",
    );
    file.push_str(&w.out);
    file.push_str("ENDSEC;\nEND-ISO-10303-21;\n");
    file
}

/// The ADVANCED_FACE of `surface` bounded by its four isoparametric edges, with its poles,
/// surface, vertices and edge curves; returns the face's id.
fn face(w: &mut Writer, surface: &Surface) -> usize {
    let nu = surface.u.len();
    let nv = surface.v.len();
    let pole = |a: usize, b: usize| surface.control[a + b * nu];

    // Poles, once each; curves reuse the surface's.
    let mut ids = vec![0usize; nu * nv];
    for b in 0..nv {
        for a in 0..nu {
            ids[a + b * nu] = w.entity(&format!("CARTESIAN_POINT('',{})", point(pole(a, b))));
        }
    }
    let grid: Vec<String> = (0..nu)
        .map(|a| format!("({})", refs((0..nv).map(|b| ids[a + b * nu]))))
        .collect();
    let (mu, ku) = multiplicities(&surface.u);
    let (mv, kv) = multiplicities(&surface.v);
    let face_surface = w.entity(&format!(
        "B_SPLINE_SURFACE_WITH_KNOTS('',{},{},({}),.UNSPECIFIED.,.F.,.F.,.F.,({}),({}),({}),({}),.UNSPECIFIED.)",
        surface.u.degree,
        surface.v.degree,
        grid.join(","),
        join(mu),
        join(mv),
        reals(&ku),
        reals(&kv)
    ));

    let corner = |w: &mut Writer, a: usize, b: usize| {
        w.entity(&format!("VERTEX_POINT('',#{})", ids[a + b * nu]))
    };
    let v00 = corner(w, 0, 0);
    let v10 = corner(w, nu - 1, 0);
    let v11 = corner(w, nu - 1, nv - 1);
    let v01 = corner(w, 0, nv - 1);
    let curve = |w: &mut Writer, knots: &KnotVector, poles: Vec<usize>| {
        let (m, k) = multiplicities(knots);
        w.entity(&format!(
            "B_SPLINE_CURVE_WITH_KNOTS('',{},({}),.UNSPECIFIED.,.F.,.F.,({}),({}),.UNSPECIFIED.)",
            knots.degree,
            refs(poles),
            join(m),
            reals(&k)
        ))
    };
    let bottom = curve(w, &surface.u, (0..nu).map(|a| ids[a]).collect());
    let right = curve(
        w,
        &surface.v,
        (0..nv).map(|b| ids[nu - 1 + b * nu]).collect(),
    );
    let top = curve(
        w,
        &surface.u,
        (0..nu).map(|a| ids[a + (nv - 1) * nu]).collect(),
    );
    let left = curve(w, &surface.v, (0..nv).map(|b| ids[b * nu]).collect());
    // Each edge runs with its curve; the loop walks (0,0) → (1,0) → (1,1) → (0,1), so the top
    // and left edges are used against their curves' direction.
    let edges = [
        (v00, v10, bottom, true),
        (v10, v11, right, true),
        (v01, v11, top, false),
        (v00, v01, left, false),
    ];
    let mut oriented = Vec::new();
    for (start, end, c, forward) in edges {
        let edge = w.entity(&format!("EDGE_CURVE('',#{start},#{end},#{c},.T.)"));
        oriented.push(w.entity(&format!(
            "ORIENTED_EDGE('',*,*,#{edge},{})",
            logical(forward)
        )));
    }
    let edge_loop = w.entity(&format!("EDGE_LOOP('',({}))", refs(oriented)));
    let bound = w.entity(&format!("FACE_OUTER_BOUND('',#{edge_loop},.T.)"));
    w.entity(&format!("ADVANCED_FACE('',(#{bound}),#{face_surface},.T.)"))
}

struct Writer {
    out: String,
    next: usize,
}

impl Writer {
    fn entity(&mut self, body: &str) -> usize {
        let id = self.next;
        self.next += 1;
        let _ = writeln!(self.out, "#{id}={body};");
        id
    }
}

/// Distinct knots and their multiplicities.
fn multiplicities(knots: &KnotVector) -> (Vec<usize>, Vec<f64>) {
    let mut m: Vec<usize> = Vec::new();
    let mut k: Vec<f64> = Vec::new();
    for &t in &knots.knots {
        if k.last() == Some(&t) {
            *m.last_mut().unwrap() += 1;
        } else {
            k.push(t);
            m.push(1);
        }
    }
    (m, k)
}

/// A STEP real: always with a decimal point, exponent as `E` (`1.E-05`), shortest round trip.
pub(crate) fn real(x: f64) -> String {
    let s = format!("{x:?}");
    let (mantissa, exponent) = match s.split_once('e') {
        Some((m, e)) => (m.to_string(), Some(e.to_string())),
        None => (s, None),
    };
    let mantissa = if mantissa.contains('.') {
        mantissa
    } else {
        format!("{mantissa}.")
    };
    match exponent {
        Some(e) => format!("{mantissa}E{e}"),
        None => mantissa,
    }
}

fn point(p: [f64; 3]) -> String {
    format!("({},{},{})", real(p[0]), real(p[1]), real(p[2]))
}

fn reals(v: &[f64]) -> String {
    v.iter().map(|&x| real(x)).collect::<Vec<_>>().join(",")
}

fn join(v: Vec<usize>) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

fn refs(ids: impl IntoIterator<Item = usize>) -> String {
    ids.into_iter()
        .map(|i| format!("#{i}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn logical(b: bool) -> &'static str {
    if b { ".T." } else { ".F." }
}

/// A name as a STEP string: apostrophes doubled, only printable ASCII kept.
fn step_string(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii() && !c.is_ascii_control() && *c != '\\')
        .collect::<String>()
        .replace('\'', "''")
}

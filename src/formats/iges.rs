//! IGES 5.3 of a fitted shape: per face one Rational B-Spline Surface entity (type 128, form 0,
//! all weights 1, flagged polynomial), with the fit's exact degrees, knots and poles in the
//! caller's coordinates, declared as millimetres.
//!
//! An untrimmed 128 is what FreeCAD, Open CASCADE and Rhino import as a face over the
//! surface's whole parameter domain, which is the fitted patch; no trimming (143/144) is
//! written, since the patch's boundary is its parameter domain's.

use crate::fit::Surface;
use crate::shape::Shape;

/// The IGES file of `shape` (caller's coordinates), named `name` in its global section.
pub fn write(shape: &Shape, name: &str) -> String {
    let real = super::step::real;
    let max_coordinate = shape
        .surfaces()
        .flat_map(|s| s.control.iter())
        .flat_map(|p| p.iter().map(|c| c.abs()))
        .fold(0.0, f64::max);

    let stamp = super::timestamp().replace(['-', ':'], "").replace('T', ".");
    let global = [
        "1H,".to_string(),
        "1H;".to_string(),
        hollerith(name),
        hollerith(&format!("{name}.igs")),
        hollerith(super::GENERATOR),
        hollerith(super::GENERATOR),
        "32".into(),
        "38".into(),
        "6".into(),
        "308".into(),
        "15".into(),
        hollerith(name),
        "1.".into(),
        "2".into(),
        hollerith("MM"),
        "1".into(),
        "1.".into(),
        hollerith(&stamp),
        "1.E-07".into(),
        real(max_coordinate),
        hollerith(""),
        hollerith(""),
        "11".into(),
        "0".into(),
        hollerith(&stamp),
    ];

    let start = vec![format!(
        "Tensor-product B-spline surface fitted by {}.",
        super::GENERATOR
    )];
    let global_lines = pack(&global, 72);
    // Per face its directory entry (two lines, numbered 2k + 1) and its parameter lines, each
    // pointing back to the entry.
    let mut directory = Vec::new();
    let mut parameter_lines: Vec<(String, String)> = Vec::new();
    for surface in shape.surfaces() {
        let lines = pack(&parameters(surface), 64);
        let entry = (directory.len() + 1).to_string();
        directory.push(field_line(&[
            "128",
            &(parameter_lines.len() + 1).to_string(),
            "0",
            "0",
            "0",
            "0",
            "0",
            "0",
            "00000000",
        ]));
        directory.push(field_line(&[
            "128",
            "0",
            "0",
            &lines.len().to_string(),
            "0",
            "",
            "",
            "PARGCN",
            "0",
        ]));
        parameter_lines.extend(lines.into_iter().map(|l| (l, entry.clone())));
    }

    let mut out = String::new();
    let mut section = |lines: &[String], letter: char| {
        for (k, line) in lines.iter().enumerate() {
            out.push_str(&format!("{line:<72}{letter}{:>7}\n", k + 1));
        }
    };
    section(&start, 'S');
    section(&global_lines, 'G');
    section(&directory, 'D');
    for (k, (line, entry)) in parameter_lines.iter().enumerate() {
        out.push_str(&format!("{line:<64}{entry:>8}P{:>7}\n", k + 1));
    }
    let terminate = format!(
        "S{:>7}G{:>7}D{:>7}P{:>7}",
        start.len(),
        global_lines.len(),
        directory.len(),
        parameter_lines.len()
    );
    out.push_str(&format!("{terminate:<72}T{:>7}\n", 1));
    out
}

/// The parameter data of `surface`'s entity 128.
fn parameters(surface: &Surface) -> Vec<String> {
    let nu = surface.u.len();
    let nv = surface.v.len();
    let real = super::step::real;
    let mut parameters: Vec<String> = vec![
        "128".into(),
        (nu - 1).to_string(),
        (nv - 1).to_string(),
        surface.u.degree.to_string(),
        surface.v.degree.to_string(),
        "0".into(),
        "0".into(),
        "1".into(),
        "0".into(),
        "0".into(),
    ];
    parameters.extend(surface.u.knots.iter().map(|&t| real(t)));
    parameters.extend(surface.v.knots.iter().map(|&t| real(t)));
    parameters.extend(std::iter::repeat_n("1.".to_string(), nu * nv));
    for p in &surface.control {
        parameters.extend(p.iter().map(|&c| real(c)));
    }
    let (u0, u1) = (surface.u.knots[0], *surface.u.knots.last().unwrap());
    let (v0, v1) = (surface.v.knots[0], *surface.v.knots.last().unwrap());
    parameters.extend([real(u0), real(u1), real(v0), real(v1)]);
    parameters
}

/// `s` as an IGES Hollerith string (`5Hhello`), printable ASCII only.
fn hollerith(s: &str) -> String {
    let s: String = s
        .chars()
        .filter(|c| c.is_ascii() && !c.is_ascii_control())
        .collect();
    format!("{}H{s}", s.len())
}

/// Parameters joined by `,` and ended by `;`, packed into lines of at most `width` columns
/// without splitting one.
fn pack(params: &[String], width: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for (k, p) in params.iter().enumerate() {
        let token = format!("{p}{}", if k + 1 == params.len() { ';' } else { ',' });
        let line = lines.last_mut().unwrap();
        if !line.is_empty() && line.len() + token.len() > width {
            lines.push(token);
        } else {
            line.push_str(&token);
        }
    }
    lines
}

/// A directory-entry line: nine right-justified 8-column fields.
fn field_line(fields: &[&str]) -> String {
    fields.iter().map(|f| format!("{f:>8}")).collect()
}

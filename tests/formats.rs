//! Point-file readers, on small files each test writes itself: every format reads back the
//! points it was given, and every kind of malformed file gets an error that names where it
//! goes wrong (and, over HTTP, a 4xx).

mod common;

use pargcn::formats::{Location, PointFormat, ReadError, read_points};

const POINTS: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.5, -2.25, 3.125],
    [1e-3, 2e3, -7.5],
    [10.0, 20.0, 30.0],
];

fn read(bytes: &[u8], format: PointFormat) -> Result<Vec<[f64; 3]>, ReadError> {
    read_points(bytes, format)
}

fn ply_header(format: &str, count: usize, coordinate: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment written by a test\nobj_info nothing\nelement vertex {count}\nproperty uchar flags\nproperty {coordinate} x\nproperty {coordinate} y\nproperty {coordinate} z\nproperty list uchar int rings\nproperty float confidence\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

fn binary_ply(big: bool, double: bool, points: &[[f64; 3]]) -> Vec<u8> {
    let mut out = ply_header(
        if big {
            "binary_big_endian"
        } else {
            "binary_little_endian"
        },
        points.len(),
        if double { "double" } else { "float" },
    )
    .into_bytes();
    let put = |out: &mut Vec<u8>, bytes: &[u8]| {
        if big {
            out.extend(bytes.iter().rev())
        } else {
            out.extend_from_slice(bytes)
        }
    };
    for p in points {
        out.push(9);
        for &c in p {
            if double {
                put(&mut out, &c.to_le_bytes());
            } else {
                put(&mut out, &(c as f32).to_le_bytes());
            }
        }
        out.push(2);
        put(&mut out, &5i32.to_le_bytes());
        put(&mut out, &6i32.to_le_bytes());
        put(&mut out, &0.5f32.to_le_bytes());
    }
    out.push(3);
    for i in 0..3i32 {
        put(&mut out, &i.to_le_bytes());
    }
    out
}

#[test]
fn ply_in_every_encoding_reads_its_vertices_and_skips_the_rest() {
    let mut ascii = ply_header("ascii", 4, "double");
    for p in POINTS {
        ascii.push_str(&format!("7 {} {} {} 2 5 6 0.5\n", p[0], p[1], p[2]));
    }
    ascii.push_str("3 0 1 2\n");
    assert_eq!(read(ascii.as_bytes(), PointFormat::Ply).unwrap(), POINTS);
    for big in [false, true] {
        assert_eq!(
            read(&binary_ply(big, true, &POINTS), PointFormat::Ply).unwrap(),
            POINTS
        );
        let single = read(&binary_ply(big, false, &POINTS), PointFormat::Ply).unwrap();
        for (a, b) in single.iter().zip(&POINTS) {
            for k in 0..3 {
                assert_eq!(a[k], b[k] as f32 as f64);
            }
        }
    }
    // The writer the tests and examples use reads back exactly.
    let written = pargcn::formats::ply::write_binary(&POINTS);
    assert_eq!(read(&written, PointFormat::Ply).unwrap(), POINTS);
}

fn location(e: &ReadError) -> Option<Location> {
    e.location
}

#[test]
fn malformed_ply_files_say_where() {
    let good = binary_ply(false, true, &POINTS);
    // Truncated binary data: the byte offset of the vertex that is cut.
    let cut = &good[..good.len() - 30];
    let e = read(cut, PointFormat::Ply).unwrap_err();
    assert!(matches!(location(&e), Some(Location::Byte(_))), "{e}");
    assert!(e.message.contains("truncated"), "{e}");
    // A vertex count larger or smaller than the data.
    let text = String::from_utf8_lossy(&good).replace("element vertex 4", "element vertex 3");
    let e = read(text.as_bytes(), PointFormat::Ply);
    assert!(e.is_err());
    let mut ascii = ply_header("ascii", 5, "double");
    for p in POINTS {
        ascii.push_str(&format!("7 {} {} {} 2 5 6 0.5\n", p[0], p[1], p[2]));
    }
    ascii.push_str("3 0 1 2\n");
    let e = read(ascii.as_bytes(), PointFormat::Ply).unwrap_err();
    assert!(e.message.contains("its header declares"), "{e}");
    // A missing coordinate and a NaN: the line.
    let mut ascii = ply_header("ascii", 2, "double");
    ascii.push_str("7 1 2 3 0 0.5\n7 1 2\n3 0 1 2\n");
    let e = read(ascii.as_bytes(), PointFormat::Ply).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(16)), "{e}");
    let mut ascii = ply_header("ascii", 2, "double");
    ascii.push_str("7 1 2 3 0 0.5\n7 1 nan 3 0 0.5\n3 0 1 2\n");
    let e = read(ascii.as_bytes(), PointFormat::Ply).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(16)), "{e}");
    assert!(e.message.contains("not a finite number"), "{e}");
    // Not a PLY at all, an empty file, no z.
    let e = read(b"solid x\n", PointFormat::Ply).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(1)), "{e}");
    assert!(read(b"", PointFormat::Ply).is_err());
    let e = read(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
        PointFormat::Ply,
    )
    .unwrap_err();
    assert!(e.message.contains("`z`"), "{e}");
    let e = read(
        b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        PointFormat::Ply,
    )
    .unwrap_err();
    assert!(e.message.contains("no points"), "{e}");
}

#[test]
fn text_files_with_headers_comments_separators_and_extra_columns() {
    let xyz = "# scanner export\n\n0 0 0\n1.5 -2.25 3.125 200 10 10\n0.001\t2000\t-7.5\n10 20 30\n";
    assert_eq!(read(xyz.as_bytes(), PointFormat::Text).unwrap(), POINTS);
    let csv = "x,y,z,intensity\n0,0,0,1\n1.5,-2.25,3.125,1\n1e-3,2e3,-7.5,1\n10,20,30,1\n";
    assert_eq!(read(csv.as_bytes(), PointFormat::Text).unwrap(), POINTS);
    let pts = "4\n0 0 0 -3 1 2 3\n1.5 -2.25 3.125 -3 1 2 3\n0.001 2000 -7.5 -3 1 2 3\n10 20 30 -3 1 2 3\n";
    assert_eq!(read(pts.as_bytes(), PointFormat::Text).unwrap(), POINTS);
    let semicolons = "0;0;0\n1.5;-2.25;3.125\n0.001;2000;-7.5\n10;20;30\n";
    assert_eq!(
        read(semicolons.as_bytes(), PointFormat::Text).unwrap(),
        POINTS
    );

    let e = read(b"1 2 3\n4 5\n", PointFormat::Text).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(2)), "{e}");
    assert!(e.message.contains("z missing"), "{e}");
    let e = read(b"1 2 3\n4 x 6\n", PointFormat::Text).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(2)), "{e}");
    let e = read(b"1 2 3\n4 NaN 6\n", PointFormat::Text).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(2)), "{e}");
    let e = read(b"5\n1 2 3\n", PointFormat::Text).unwrap_err();
    assert!(e.message.contains("declares 5 points"), "{e}");
    assert!(
        read(b"", PointFormat::Text)
            .unwrap_err()
            .message
            .contains("no points")
    );
    assert!(read(&[0xff, 0xfe, 0, 1], PointFormat::Text).is_err());
}

#[test]
fn obj_reads_its_v_lines_only() {
    let obj = "# mesh\nmtllib a.mtl\nv 0 0 0\nv 1.5 -2.25 3.125 1 0 0\nvn 0 0 1\nvt 0.5 0.5\nv 0.001 2000 -7.5\nv 10 20 30 1.0\nf 1 2 3\n";
    assert_eq!(read(obj.as_bytes(), PointFormat::Obj).unwrap(), POINTS);
    let e = read(b"v 1 2 3\nv 1 2\n", PointFormat::Obj).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(2)), "{e}");
    assert!(
        read(b"f 1 2 3\n", PointFormat::Obj)
            .unwrap_err()
            .message
            .contains("no points")
    );
}

fn pcd_header(data: &str, n: usize) -> String {
    format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS rgb x y z\nSIZE 4 8 8 8\nTYPE U F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    )
}

#[test]
fn pcd_ascii_and_binary() {
    let mut ascii = pcd_header("ascii", 4);
    for p in POINTS {
        ascii.push_str(&format!("4278190080 {} {} {}\n", p[0], p[1], p[2]));
    }
    assert_eq!(read(ascii.as_bytes(), PointFormat::Pcd).unwrap(), POINTS);
    let mut binary = pcd_header("binary", 4).into_bytes();
    for p in POINTS {
        binary.extend_from_slice(&7u32.to_le_bytes());
        for c in p {
            binary.extend_from_slice(&c.to_le_bytes());
        }
    }
    assert_eq!(read(&binary, PointFormat::Pcd).unwrap(), POINTS);
    let e = read(&binary[..binary.len() - 5], PointFormat::Pcd).unwrap_err();
    assert!(
        matches!(location(&e), Some(Location::Byte(_))) && e.message.contains("truncated"),
        "{e}"
    );
    let e = read(
        pcd_header("binary_compressed", 4).as_bytes(),
        PointFormat::Pcd,
    )
    .unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(11)), "{e}");
    let mut short = pcd_header("ascii", 2);
    short.push_str("1 2 3 4\n1 2 3\n");
    let e = read(short.as_bytes(), PointFormat::Pcd).unwrap_err();
    assert_eq!(location(&e), Some(Location::Line(13)), "{e}");
}

#[test]
fn las_and_laz_apply_scale_and_offset() {
    for compressed in [false, true] {
        let mut builder = las::Builder::from((1, 4));
        builder.point_format.is_compressed = compressed;
        builder.transforms = las::Vector {
            x: las::Transform {
                scale: 0.001,
                offset: 100.0,
            },
            y: las::Transform {
                scale: 0.001,
                offset: -50.0,
            },
            z: las::Transform {
                scale: 0.0005,
                offset: 0.0,
            },
        };
        let header = builder.into_header().unwrap();
        let mut writer = las::Writer::new(std::io::Cursor::new(Vec::new()), header).unwrap();
        for p in POINTS {
            writer
                .write_point(las::Point {
                    x: p[0],
                    y: p[1],
                    z: p[2],
                    ..Default::default()
                })
                .unwrap();
        }
        let bytes = writer.into_inner().unwrap().into_inner();
        let got = read(&bytes, PointFormat::Las).unwrap();
        for (a, b) in got.iter().zip(&POINTS) {
            for k in 0..3 {
                assert!(
                    (a[k] - b[k]).abs() < 1e-3,
                    "{a:?} {b:?} (compressed {compressed})"
                );
            }
        }
        // A file cut inside its point records.
        let e = read(&bytes[..bytes.len() - 10], PointFormat::Las).unwrap_err();
        assert_eq!(e.format, "LAS", "{e}");
    }
    assert!(read(b"LASF but not really", PointFormat::Las).is_err());
}

#[test]
fn e57_reads_the_first_scan() {
    let bytes = pargcn::formats::e57::write(&POINTS, &|xml| xml);
    assert_eq!(read(&bytes, PointFormat::E57).unwrap(), POINTS);
    assert!(read(&bytes[..bytes.len() / 2], PointFormat::E57).is_err());
}

#[test]
fn formats_are_known_by_extension_and_content_type() {
    for (name, format) in [
        ("scan.PLY", PointFormat::Ply),
        ("a.b.xyz", PointFormat::Text),
        ("x.pts", PointFormat::Text),
        ("x.csv", PointFormat::Text),
        ("x.txt", PointFormat::Text),
        ("m.obj", PointFormat::Obj),
        ("c.pcd", PointFormat::Pcd),
        ("l.las", PointFormat::Las),
        ("l.laz", PointFormat::Las),
        ("s.e57", PointFormat::E57),
    ] {
        assert_eq!(PointFormat::from_name(name), Some(format), "{name}");
    }
    assert_eq!(PointFormat::from_name("scan.stl"), None);
    assert_eq!(PointFormat::from_name("scan"), None);
    assert_eq!(
        PointFormat::from_content_type("text/csv; charset=utf-8"),
        Some(PointFormat::Text)
    );
}

#[test]
fn malformed_files_over_http_are_4xx_naming_the_place_and_the_server_stays_up() {
    let server = common::Server::start(&[]);
    let post = |file: &str, data: &[u8]| {
        let (content_type, body) =
            common::multipart(&[("cloud", Some(file), "application/octet-stream", data)]);
        common::request(
            &server.addr,
            "POST",
            "/v1/parameterize",
            &[("Content-Type", &content_type)],
            &body,
        )
    };
    let good = binary_ply(false, true, &POINTS);
    let cases: Vec<(&str, Vec<u8>, u16, &str, &str)> = vec![
        (
            "scan.ply",
            good[..good.len() - 30].to_vec(),
            422,
            "point-file",
            "byte",
        ),
        (
            "scan.xyz",
            b"1 2 3\n4 5\n".to_vec(),
            422,
            "point-file",
            "line 2",
        ),
        (
            "scan.xyz",
            b"1 2 3\n4 nan 5\n".to_vec(),
            422,
            "point-file",
            "line 2",
        ),
        ("scan.ply", Vec::new(), 422, "point-file", "line 1"),
        ("scan.xyz", Vec::new(), 422, "point-file", "no points"),
        (
            "scan.stl",
            b"solid".to_vec(),
            400,
            "unknown-format",
            "scan.stl",
        ),
    ];
    for (file, data, status, kind, place) in cases {
        let reply = post(file, &data);
        assert_eq!(reply.status, status, "{file}: {}", reply.text());
        let problem = reply.json();
        assert_eq!(
            problem["type"],
            format!("urn:pargcn:problem:{kind}"),
            "{problem}"
        );
        assert!(
            problem["detail"].as_str().unwrap().contains(place),
            "{problem}"
        );
    }
    // A form without its cloud, and with an unknown part.
    let (content_type, body) = common::multipart(&[("options", None, "application/json", b"{}")]);
    let reply = common::request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", &content_type)],
        &body,
    );
    assert_eq!(reply.status, 400, "{}", reply.text());
    let (content_type, body) =
        common::multipart(&[("clouds", Some("a.xyz"), "text/plain", b"1 2 3")]);
    let reply = common::request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", &content_type)],
        &body,
    );
    assert_eq!(reply.status, 400, "{}", reply.text());
    assert!(reply.text().contains("clouds"));
    assert_eq!(server.get("/healthz").status, 200);
}

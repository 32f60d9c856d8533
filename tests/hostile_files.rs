//! Issue 37's hostile and careless files: a header's promise costs nothing until the bytes
//! behind it are there, every reader's count disagreeing with its data is the same error
//! naming both numbers, a repeated form part is refused, and a European CSV is read as it was
//! written. Each of these was once answered wrongly (gigabytes held, a hang, a silent first-N,
//! the second part winning, a garbage surface).

mod common;

use common::{Server, multipart, request};
use pargcn::formats::{PointFormat, ReadError, read_points, read_points_at_most};
use std::time::Duration;

const POINTS: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.5, -2.25, 3.125],
    [0.001, 2000.0, -7.5],
    [10.0, 20.0, 30.0],
];

/// A LAS 1.2 header alone (227 bytes) whose point record length is 65,535 bytes and whose
/// count is `count`, with no point data: issue 37's finding 1 (the soak sends it too).
fn las_header_only(count: u32) -> Vec<u8> {
    let bytes = pargcn::bench::soak::las_header_only(count).unwrap();
    assert_eq!(bytes.len(), 227);
    bytes
}

/// A LAS 1.2 (or LAZ) file of `points`.
fn las_file(points: &[[f64; 3]], compressed: bool) -> Vec<u8> {
    pargcn::formats::las::write(points, (1, 2), compressed)
}

/// An E57 file of `POINTS`, its XML passed through `edit` (a broken writer's).
fn e57_file(edit: &dyn Fn(String) -> String) -> Vec<u8> {
    pargcn::formats::e57::write(&POINTS, edit)
}

fn with_las_count(mut bytes: Vec<u8>, count: u32) -> Vec<u8> {
    bytes[107..111].copy_from_slice(&count.to_le_bytes());
    bytes
}

/// The peak resident memory of a process so far (VmHWM), bytes.
fn peak_rss(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace()
        .nth(1)
        .unwrap()
        .parse::<u64>()
        .unwrap()
        * 1024
}

fn post_file(server: &Server, file: &str, data: &[u8]) -> common::Reply {
    let (content_type, body) =
        multipart(&[("cloud", Some(file), "application/octet-stream", data)]);
    request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", &content_type)],
        &body,
    )
}

#[test]
fn a_las_header_promising_gigabytes_is_refused_without_allocating_them() {
    // The allocation itself is measured below, as the server's peak RSS.
    for count in [65_536, 1_000_000, u32::MAX] {
        let e = read_points(&las_header_only(count), PointFormat::Las).unwrap_err();
        assert!(
            e.message.contains(&format!("declares {count} points"))
                && e.message.contains("holds 0"),
            "{e}"
        );
    }
    // Over real TCP, at the server's defaults: a 4xx, and the server's peak memory stays put
    // (it grew by 4 GiB per request before, 8.3 GB for three in parallel).
    let server = Server::start(&[]);
    assert_eq!(server.get("/healthz").status, 200);
    let before = peak_rss(server.child.id());
    std::thread::scope(|s| {
        for _ in 0..3 {
            s.spawn(|| {
                let reply = post_file(&server, "scan.las", &las_header_only(65_536));
                assert_eq!(reply.status, 422, "{}", reply.text());
                assert!(
                    reply.text().contains("declares 65536 points"),
                    "{}",
                    reply.text()
                );
            });
        }
    });
    let grown = peak_rss(server.child.id()).saturating_sub(before);
    assert!(
        grown < 300 << 20,
        "the server's peak RSS grew by {grown} bytes"
    );
    // A header count above what the server takes is a 413 before anything is read.
    let reply = post_file(&server, "scan.las", &las_header_only(50_000_000));
    assert_eq!(reply.status, 413, "{}", reply.text());
    assert_eq!(reply.json()["type"], "urn:pargcn:problem:too-many-points");
    assert_eq!(server.get("/healthz").status, 200);
}

#[test]
fn a_laz_chunk_table_is_checked_before_laz_sizes_it() {
    let bytes = las_file(&POINTS, true);
    assert_eq!(read_points(&bytes, PointFormat::Las).unwrap().len(), 4);
    // The chunk table's offset is the first 8 bytes of the point data; its second u32 is the
    // number of chunks, which laz allocates a table for (64 GiB at u32::MAX).
    let start = u32::from_le_bytes(bytes[96..100].try_into().unwrap()) as usize;
    let table = i64::from_le_bytes(bytes[start..start + 8].try_into().unwrap()) as usize;
    let mut hostile = bytes.clone();
    hostile[table + 4..table + 8].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = read_points(&hostile, PointFormat::Las).unwrap_err();
    assert!(e.message.contains("4294967295 chunks"), "{e}");
    // A chunk table said to lie outside the file.
    let mut hostile = bytes.clone();
    hostile[start..start + 8].copy_from_slice(&(1i64 << 40).to_le_bytes());
    let e = read_points(&hostile, PointFormat::Las).unwrap_err();
    assert!(e.message.contains("outside the file"), "{e}");
}

#[test]
fn a_laz_chunk_table_that_cannot_hold_the_points_is_refused() {
    // A 535-byte file fuzz/readers.sh found: variable-size chunks and a chunk table listing
    // none, which laz indexed anyway (a panic).
    let file = include_bytes!("fixtures/laz-variable-chunks-empty-table.las");
    let e = read_points(file, PointFormat::Las).unwrap_err();
    assert!(
        e.message.contains("declares 24 points, the data holds 0"),
        "{e}"
    );
    // Another: the laszip VLR's items larger than the header's point record, which laz cut
    // the record into (a panic).
    let file = include_bytes!("fixtures/laz-items-larger-than-the-record.las");
    let e = read_points(file, PointFormat::Las).unwrap_err();
    assert!(e.message.contains("the laszip VLR's items take"), "{e}");
}

#[test]
fn an_evlr_that_runs_past_the_file_is_refused_before_the_crate_reads_it() {
    // LAS 1.4: the first EVLR's u64 length sizes the crate's buffer. Here 64 GiB, in a file
    // of a few hundred bytes.
    let mut bytes = pargcn::formats::las::write(&POINTS, (1, 4), false);
    assert_eq!(read_points(&bytes, PointFormat::Las).unwrap().len(), 4);
    let at = bytes.len() as u64;
    bytes[235..243].copy_from_slice(&at.to_le_bytes());
    bytes[243..247].copy_from_slice(&1u32.to_le_bytes());
    let mut evlr = vec![0u8; 60];
    evlr[20..28].copy_from_slice(&(1u64 << 36).to_le_bytes());
    bytes.extend_from_slice(&evlr);
    let e = read_points(&bytes, PointFormat::Las).unwrap_err();
    assert!(e.message.contains("runs past the file"), "{e}");
}

#[test]
fn every_reader_refuses_a_count_that_disagrees_with_its_data_naming_both() {
    let both = |e: &ReadError, declared: usize, held: usize| {
        assert!(
            e.message.contains(&format!(
                "declares {declared} points, the data holds {held}"
            )),
            "{e}"
        );
    };
    // LAS: a count below the records was once the first N points, silently.
    let las = las_file(&POINTS, false);
    both(
        &read_points(&with_las_count(las.clone(), 2), PointFormat::Las).unwrap_err(),
        2,
        4,
    );
    both(
        &read_points(&with_las_count(las.clone(), 9), PointFormat::Las).unwrap_err(),
        9,
        4,
    );
    assert_eq!(read_points(&las, PointFormat::Las).unwrap().len(), 4);
    // PLY, binary and ascii, above and below.
    let ply = pargcn::formats::ply::write_binary(&POINTS);
    let text = |from: &str, to: &str| {
        let s = String::from_utf8_lossy(&ply[..ply.len() - 96]).replace(from, to);
        let mut b = s.into_bytes();
        b.extend_from_slice(&ply[ply.len() - 96..]);
        b
    };
    both(
        &read_points(&text("vertex 4", "vertex 3"), PointFormat::Ply).unwrap_err(),
        3,
        4,
    );
    both(
        &read_points(&text("vertex 4", "vertex 5"), PointFormat::Ply).unwrap_err(),
        5,
        4,
    );
    let ascii = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n0 0 0\n1 0 0\n0 1 0\n1 1 1\n";
    both(
        &read_points(ascii.as_bytes(), PointFormat::Ply).unwrap_err(),
        3,
        4,
    );
    // PCD, binary and ascii.
    let pcd = |count: usize, data: &str| {
        format!(
            "VERSION .7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {count}\nHEIGHT 1\nPOINTS {count}\nDATA {data}\n"
        )
    };
    let mut binary = pcd(3, "binary").into_bytes();
    for p in POINTS {
        for c in p {
            binary.extend_from_slice(&c.to_le_bytes());
        }
    }
    both(&read_points(&binary, PointFormat::Pcd).unwrap_err(), 3, 4);
    let mut ascii = pcd(6, "ascii");
    for p in POINTS {
        ascii.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    both(
        &read_points(ascii.as_bytes(), PointFormat::Pcd).unwrap_err(),
        6,
        4,
    );
    // E57: a recordCount below the data was once the first N points, silently.
    assert_eq!(
        read_points(&e57_file(&|x| x), PointFormat::E57).unwrap(),
        POINTS
    );
    for count in [2, 6] {
        let file = e57_file(&|xml: String| {
            assert!(xml.contains("recordCount=\"4\""), "{xml}");
            xml.replace("recordCount=\"4\"", &format!("recordCount=\"{count}\""))
        });
        both(&read_points(&file, PointFormat::E57).unwrap_err(), count, 4);
    }
    // A PTS count line.
    both(
        &read_points(b"3\n0 0 0\n1 0 0\n0 1 0\n1 1 1\n", PointFormat::Text).unwrap_err(),
        3,
        4,
    );
}

#[test]
fn a_header_count_above_the_limit_is_refused_before_reading() {
    let ply = pargcn::formats::ply::write_binary(&POINTS);
    let e = read_points_at_most(&ply, PointFormat::Ply, 3).unwrap_err();
    assert_eq!(e.exceeds, Some((4, 3)), "{e}");
    let e = read_points_at_most(b"0 0 0\n1 0 0\n0 1 0\n1 1 1\n", PointFormat::Text, 3).unwrap_err();
    assert_eq!(e.exceeds, Some((4, 3)), "{e}");
    assert_eq!(
        read_points_at_most(&ply, PointFormat::Ply, 4).unwrap(),
        POINTS
    );
}

#[test]
fn an_e57_scan_of_only_constant_fields_is_refused_not_generated_forever() {
    use e57::{E57Writer, Record, RecordDataType, RecordName, RecordValue};
    // The crate's writer refuses zero-bit fields itself, so the scan is written with one-bit
    // integers and its XML then says min = max, as a hostile or broken writer would.
    let mut bytes = std::io::Cursor::new(Vec::new());
    {
        let mut writer = E57Writer::new(&mut bytes, "file-guid").unwrap();
        let one_bit = |name| Record {
            name,
            data_type: RecordDataType::Integer { min: 0, max: 1 },
        };
        let prototype = vec![
            one_bit(RecordName::CartesianX),
            one_bit(RecordName::CartesianY),
            one_bit(RecordName::CartesianZ),
        ];
        let mut scan = writer.add_pointcloud("scan-guid", prototype).unwrap();
        for k in 0..3 {
            scan.add_point(vec![RecordValue::Integer(k % 2); 3])
                .unwrap();
        }
        scan.finalize().unwrap();
        writer
            .finalize_customized_xml(|xml| {
                assert!(xml.contains("maximum=\"1\""), "{xml}");
                Ok(xml.replace("maximum=\"1\"", "maximum=\"0\""))
            })
            .unwrap();
    }
    let e = read_points(&bytes.into_inner(), PointFormat::E57).unwrap_err();
    assert!(e.message.contains("zero bits"), "{e}");
}

#[test]
fn an_e57_xml_section_past_the_file_is_refused_before_it_is_allocated() {
    let mut bytes = e57_file(&|x| x);
    // The crate zero-filled the stated length (up to 50 MiB) before reading it.
    bytes[32..40].copy_from_slice(&(50u64 << 20).to_le_bytes());
    let e = read_points(&bytes, PointFormat::E57).unwrap_err();
    assert!(e.message.contains("past the file"), "{e}");
}

#[test]
fn text_files_are_read_in_their_own_dialect() {
    // Semicolons between fields and decimal commas: a European spreadsheet's export, once
    // read as (5, 6064, 9).
    let european = "x;y;z\n5,6064;9,5542;0,4374\n1,5;-2,25;3,125\n0;0;7\n";
    assert_eq!(
        read_points(european.as_bytes(), PointFormat::Text).unwrap(),
        [
            [5.6064, 9.5542, 0.4374],
            [1.5, -2.25, 3.125],
            [0.0, 0.0, 7.0]
        ]
    );
    // The ordinary CSV and whitespace files stay as they were.
    assert_eq!(
        read_points(b"0,0,0\n1.5, -2.25, 3.125\n", PointFormat::Text).unwrap(),
        [[0.0, 0.0, 0.0], [1.5, -2.25, 3.125]]
    );
    // Columns after the coordinates are not read, so their commas do not matter; nor do
    // semicolons between decimal points.
    for (file, first) in [
        ("100,200,300 255,255,255\n", [100.0, 200.0, 300.0]),
        ("1.0 2.0 3.0 0,5 0,7\n", [1.0, 2.0, 3.0]),
        ("1,5;2,5;3,5;255,255,255\n", [1.5, 2.5, 3.5]),
        ("1,2,3\n4;5;6\n", [1.0, 2.0, 3.0]),
    ] {
        let points = read_points(file.as_bytes(), PointFormat::Text).unwrap();
        assert_eq!(points[0], first, "{file:?}");
    }
    // Ambiguous: commas inside whitespace-separated fields; or a line in another dialect
    // than the first point's. Each names its line.
    for (file, line) in [
        ("1,5 2,5 3,5\n", 1),
        ("# scan\n1 2 3\n4,5 6 7\n", 3),
        ("1,2,3\n4,5;6,5;7,5\n", 2),
        ("1;2;3\n4,5.5;6;7\n", 2),
    ] {
        let e = read_points(file.as_bytes(), PointFormat::Text).unwrap_err();
        assert_eq!(
            e.location,
            Some(pargcn::formats::Location::Line(line)),
            "{file:?}: {e}"
        );
    }
}

#[test]
fn a_repeated_form_part_is_refused_naming_it() {
    let server = Server::start(&[]);
    let xyz = b"0 0 0\n1 0 0\n0 1 0\n1 1 0.1\n0.5 0.5 0.2\n";
    for parts in [
        vec![
            ("cloud", Some("a.xyz"), "text/plain", &xyz[..]),
            ("cloud", Some("b.xyz"), "text/plain", &xyz[..]),
        ],
        vec![
            ("cloud", Some("a.xyz"), "text/plain", &xyz[..]),
            ("options", None, "application/json", &b"{}"[..]),
            (
                "options",
                None,
                "application/json",
                &b"{\"method\": \"lpsp\"}"[..],
            ),
        ],
    ] {
        let name = parts.last().unwrap().0;
        let (content_type, body) = multipart(&parts);
        let reply = request(
            &server.addr,
            "POST",
            "/v1/parameterize",
            &[("Content-Type", &content_type)],
            &body,
        );
        assert_eq!(reply.status, 400, "{}", reply.text());
        let problem = reply.json();
        assert_eq!(problem["field"], name, "{problem}");
        assert!(
            problem["detail"]
                .as_str()
                .unwrap()
                .contains(&format!("more than one `{name}`")),
            "{problem}"
        );
    }
}

#[test]
fn with_refuse_laz_a_laz_file_is_415_and_las_still_read() {
    let server = Server::start(&["--refuse-laz"]);
    let reply = post_file(&server, "scan.laz", &las_file(&POINTS, true));
    assert_eq!(reply.status, 415, "{}", reply.text());
    assert!(reply.text().contains("--refuse-laz"), "{}", reply.text());
    // An uncompressed LAS passes the check (and gets the pipeline's answer for four points).
    let reply = post_file(&server, "scan.las", &las_file(&POINTS, false));
    assert_ne!(reply.status, 415, "{}", reply.text());
    assert!(pargcn::formats::las::is_compressed(&las_file(
        &POINTS, true
    )));
    assert!(!pargcn::formats::las::is_compressed(&las_file(
        &POINTS, false
    )));
}

/// A 1,610-byte LAZ file the las fuzz target found under AddressSanitizer: its GPS-time stream
/// keeps "switching sequence", and laz's decoder recurses once per switch until the stack
/// overflows, which aborted the whole server (SIGABRT; Rust cannot catch a stack overflow). The
/// server decompresses LAZ in a child (`formats::laz_child`): the file is a 422 and the server
/// answers the next request, a valid LAZ file read as before.
#[test]
fn a_laz_stream_that_overflows_the_decoders_stack_is_a_422_and_the_server_stays_up() {
    let file = include_bytes!("fixtures/laz-gps-time-recursion.las");
    let server = Server::start(&[]);
    let reply = post_file(&server, "scan.laz", file);
    assert_eq!(reply.status, 422, "{}", reply.text());
    assert!(reply.text().contains("point-file"), "{}", reply.text());
    assert!(reply.text().contains("crashed"), "{}", reply.text());
    let health = request(&server.addr, "GET", "/healthz", &[], b"");
    assert_eq!(health.status, 200);
    // A valid LAZ scan still decompresses, through the same child: 4 points are too few for
    // the pipeline, and that is its answer, not the reader's.
    let reply = post_file(&server, "scan.laz", &las_file(&POINTS, true));
    assert_eq!(reply.status, 422, "{}", reply.text());
    assert!(!reply.text().contains("point-file"), "{}", reply.text());
}

/// The child's answers, each kind: points as read in-process, the reader's own error with its
/// location, a crash, and a child past its time killed.
#[test]
fn the_laz_child_answers_points_errors_crashes_and_timeouts() {
    use pargcn::formats::laz_child::Isolation;
    let child = Isolation {
        command: vec![env!("CARGO_BIN_EXE_pargcn").into(), "laz-child".into()],
        timeout: Duration::from_secs(60),
    };
    let valid = las_file(&POINTS, true);
    assert_eq!(child.decompress(&valid, 100).unwrap(), POINTS.to_vec());
    // Many at once take turns (at most one child per core) and all answer.
    std::thread::scope(|s| {
        let all: Vec<_> = (0..8)
            .map(|_| s.spawn(|| child.decompress(&valid, 100)))
            .collect();
        for h in all {
            assert_eq!(h.join().unwrap().unwrap(), POINTS.to_vec());
        }
    });
    // An error of the reader comes back as it was made, location and all.
    let truncated = &valid[..valid.len() - 8];
    let inside = read_points_at_most(truncated, PointFormat::Las, 100);
    let outside = child.decompress(truncated, 100);
    assert_eq!(outside, inside.map(|p| p.to_vec()));
    assert!(outside.is_err());
    let crash = child
        .decompress(
            include_bytes!("fixtures/laz-gps-time-recursion.las"),
            1 << 20,
        )
        .unwrap_err();
    assert!(crash.message.contains("crashed"), "{crash}");
    let hang = Isolation {
        command: vec![
            "sh".into(),
            "-c".into(),
            "exec sleep 30".into(),
            "sh".into(),
        ],
        timeout: Duration::from_millis(200),
    };
    let e = hang.decompress(&valid, 100).unwrap_err();
    assert!(e.message.contains("longer than 0.2 s"), "{e}");
}

//! A `pargcn serve` child process on a free port, and a minimal HTTP/1.1 client over a real
//! TCP socket (std only: what is tested is the server, not a client library).
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn shiphull() -> String {
    std::fs::read_to_string(root().join("../shared/cases/real/shiphull-264.json")).unwrap()
}

/// The shiphull request with `method` and no correction, as JSON text.
pub fn shiphull_with(method: &str) -> String {
    let mut v: serde_json::Value = serde_json::from_str(&shiphull()).unwrap();
    v["method"] = method.into();
    v.as_object_mut().unwrap().remove("correction");
    v.to_string()
}

/// A running server; killed on drop.
pub struct Server {
    pub child: Child,
    pub addr: String,
}

impl Server {
    /// Starts `pargcn serve --addr 127.0.0.1:0 ARGS` and waits for its address line.
    pub fn start(args: &[&str]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_pargcn"))
            .args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .env("PARGCN_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line).unwrap();
        let addr = line
            .trim()
            .strip_prefix("pargcn listening on http://")
            .unwrap_or_else(|| panic!("unexpected first line: {line}"))
            .to_string();
        Server { child, addr }
    }

    pub fn get(&self, path: &str) -> Reply {
        request(&self.addr, "GET", path, &[], b"")
    }

    pub fn post_json(&self, body: &str) -> Reply {
        request(
            &self.addr,
            "POST",
            "/v1/parameterize",
            &[("Content-Type", "application/json")],
            body.as_bytes(),
        )
    }

    /// `POST /v1/parameterize` in protobuf, asking for a protobuf answer.
    pub fn post_protobuf(&self, body: &[u8]) -> Reply {
        request(
            &self.addr,
            "POST",
            "/v1/parameterize",
            &[
                ("Content-Type", "application/protobuf"),
                ("Accept", "application/protobuf"),
            ],
            body,
        )
    }

    /// Sends a signal to the server process.
    pub fn signal(&self, name: &str) {
        let status = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A parsed HTTP answer.
#[derive(Debug, Clone)]
pub struct Reply {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "status {}: body is not JSON ({e}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

/// One request on a fresh connection (`Connection: close`); chunked bodies are decoded.
pub fn request(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> Reply {
    try_request(addr, method, path, headers, body).unwrap()
}

pub fn try_request(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> std::io::Result<Reply> {
    let mut stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(120)))?;
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw)?;
    parse(&raw).ok_or_else(|| std::io::Error::other("unparsable HTTP answer"))
}

fn parse(raw: &[u8]) -> Option<Reply> {
    let end = raw.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = std::str::from_utf8(&raw[..end]).ok()?;
    let mut lines = head.split("\r\n");
    let status = lines.next()?.split_whitespace().nth(1)?.parse().ok()?;
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let mut body = raw[end + 4..].to_vec();
    let chunked = headers.iter().any(|(k, v)| {
        k.eq_ignore_ascii_case("transfer-encoding") && v.eq_ignore_ascii_case("chunked")
    });
    if chunked {
        let mut out = Vec::new();
        let mut rest = &body[..];
        loop {
            let line_end = rest.windows(2).position(|w| w == b"\r\n")?;
            let size =
                usize::from_str_radix(std::str::from_utf8(&rest[..line_end]).ok()?.trim(), 16)
                    .ok()?;
            rest = &rest[line_end + 2..];
            if size == 0 {
                break;
            }
            out.extend_from_slice(&rest[..size]);
            rest = &rest[size + 2..];
        }
        body = out;
    }
    Some(Reply {
        status,
        headers,
        body,
    })
}

/// A `multipart/form-data` body of `(name, file name, content type, data)` parts, and its
/// Content-Type.
pub fn multipart(parts: &[(&str, Option<&str>, &str, &[u8])]) -> (String, Vec<u8>) {
    let boundary = "pargcn-test-boundary-7f3a";
    let mut body = Vec::new();
    for (name, file, content_type, data) in parts {
        body.extend_from_slice(format!("--{boundary}\r\n").as_bytes());
        match file {
            Some(f) => body.extend_from_slice(
                format!("Content-Disposition: form-data; name=\"{name}\"; filename=\"{f}\"\r\n")
                    .as_bytes(),
            ),
            None => body.extend_from_slice(
                format!("Content-Disposition: form-data; name=\"{name}\"\r\n").as_bytes(),
            ),
        }
        body.extend_from_slice(format!("Content-Type: {content_type}\r\n\r\n").as_bytes());
        body.extend_from_slice(data);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={boundary}"), body)
}

/// A case file's points as a binary big-endian PLY with extra vertex properties around the
/// coordinates and an empty face element: what a scanner's export looks like.
pub fn scan_ply(points: &[[f64; 3]]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_big_endian 1.0\ncomment a scan\nelement vertex {}\nproperty float intensity\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty list uchar int extra\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        out.extend_from_slice(&0.5f32.to_be_bytes());
        for c in p {
            out.extend_from_slice(&c.to_be_bytes());
        }
        out.push(200);
        out.push(1);
        out.extend_from_slice(&7i32.to_be_bytes());
    }
    out
}

/// The points of a case file under `../shared/cases/real/`.
pub fn case_points(name: &str) -> Vec<[f64; 3]> {
    let text =
        std::fs::read_to_string(root().join(format!("../shared/cases/real/{name}.json"))).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    serde_json::from_value(v["points"].clone()).unwrap()
}

/// The cloud's largest extent along an axis: the unit-cube frame's scale.
pub fn extent(points: &[[f64; 3]]) -> f64 {
    (0..3)
        .map(|a| {
            let (lo, hi) = points.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                (lo.min(p[a]), hi.max(p[a]))
            });
            hi - lo
        })
        .fold(0.0, f64::max)
}

/// Runs a project setup script under `tests/` (`cad/setup-occ.sh`) and returns what it
/// printed (a path).
pub fn setup(script: &str) -> String {
    let out = Command::new(root().join("tests").join(script))
        .output()
        .unwrap_or_else(|e| panic!("tests/{script}: {e}"));
    assert!(
        out.status.success(),
        "tests/{script} failed (it installs what this test needs; network access is required the first time):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

//! PLY reading and writing on the real files in `shared/data/splats` and on damaged inputs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use gsnav_renderer::data;
use gsnav_renderer::ply::{self, InvalidSplats, PlyError};
use std::path::PathBuf;

fn splat_dir() -> Option<PathBuf> {
    data::data_dir_or_skip("PLY tests on real splat files").map(|d| d.join("splats"))
}

/// Splat counts from shared/data/README.md (and each file's header).
const EXPECTED: &[(&str, usize, u32)] = &[
    ("playbot_lod4.ply", 8406, 2),
    ("playbot_lod5.ply", 3000, 2),
    ("fruit_drops_minimal.ply", 4721, 3),
    ("guitar_opacity_gt0.5.ply", 31311, 0),
    ("biker_opacity_gt0.8.ply", 17817, 0),
    ("donut.ply", 45624, 0),
    ("train_first1000.ply", 1000, 3),
    ("nine_splats_inf_opacity.ply", 9, 3),
];

#[test]
fn every_real_file_loads_with_the_right_count_and_degree() {
    let Some(dir) = splat_dir() else { return };
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "ply") {
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let g = ply::read_ply(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        g.validate().unwrap();
        let &(_, n, degree) = EXPECTED.iter().find(|(f, _, _)| *f == name).unwrap_or_else(|| panic!("unexpected file {name}"));
        assert_eq!(g.len(), n, "{name}");
        assert_eq!(g.sh_degree, degree, "{name}");
        seen += 1;
    }
    assert_eq!(seen, EXPECTED.len());
}

#[test]
fn infinite_opacity_and_extra_properties_are_handled() {
    let Some(dir) = splat_dir() else { return };
    let g = ply::read_ply(dir.join("nine_splats_inf_opacity.ply")).unwrap();
    assert!(g.opacity_logits.iter().all(|o| *o == f32::INFINITY));
    assert!((0..g.len()).all(|i| g.opacity(i) == 1.0));
    let r = ply::read_ply_with(dir.join("fruit_drops_minimal.ply"), InvalidSplats::Error).unwrap();
    assert!(r.ignored_properties.iter().any(|p| p == "transform"), "{:?}", r.ignored_properties);
    assert_eq!(r.dropped, 0);
}

#[test]
fn channel_major_f_rest_is_read_per_channel() {
    // A hand-written ASCII file with SH degree 1: f_rest_0..2 are R, 3..5 G, 6..8 B.
    let text = "ply\nformat ascii 1.0\nelement vertex 1\n\
        property float rot_0\nproperty float rot_1\nproperty float rot_2\nproperty float rot_3\n\
        property float x\nproperty float y\nproperty float z\n\
        property float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\n\
        property float f_rest_0\nproperty float f_rest_1\nproperty float f_rest_2\nproperty float f_rest_3\nproperty float f_rest_4\nproperty float f_rest_5\nproperty float f_rest_6\nproperty float f_rest_7\nproperty float f_rest_8\n\
        property float opacity\nproperty float scale_0\nproperty float scale_1\nproperty float scale_2\nproperty uchar extra\nend_header\n\
        1 0 0 0  1 2 3  0.1 0.2 0.3  10 11 12 20 21 22 30 31 32  0.5 -1 -2 -3 7\n";
    let r = ply::parse_ply(text.as_bytes(), InvalidSplats::Error).unwrap();
    let g = r.gaussians;
    assert_eq!(g.sh_degree, 1);
    assert_eq!(g.means[0], [1.0, 2.0, 3.0]);
    assert_eq!(g.sh_of(0), &[[0.1, 0.2, 0.3], [10.0, 20.0, 30.0], [11.0, 21.0, 31.0], [12.0, 22.0, 32.0]]);
    assert_eq!(g.log_scales[0], [-1.0, -2.0, -3.0]);
    assert_eq!(r.ignored_properties, vec!["extra".to_string()]);
}

#[test]
fn save_then_load_round_trips_bit_exactly() {
    let Some(dir) = splat_dir() else { return };
    let tmp = std::env::temp_dir().join(format!("gsnav-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    for (name, _, _) in EXPECTED {
        let g = ply::read_ply(dir.join(name)).unwrap();
        let out = tmp.join(name);
        ply::write_ply(&out, &g).unwrap();
        let back = ply::read_ply(&out).unwrap();
        let bits3 = |v: &Vec<[f32; 3]>| v.iter().flat_map(|a| a.map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits3(&g.means), bits3(&back.means), "{name} means");
        assert_eq!(bits3(&g.log_scales), bits3(&back.log_scales), "{name} scales");
        assert_eq!(bits3(&g.sh), bits3(&back.sh), "{name} sh");
        let rot = |v: &Vec<[f32; 4]>| v.iter().flat_map(|a| a.map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(rot(&g.rotations), rot(&back.rotations), "{name} rotations");
        let op = |v: &Vec<f32>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(op(&g.opacity_logits), op(&back.opacity_logits), "{name} opacity");
        assert_eq!(g.sh_degree, back.sh_degree);
    }
    // Labels survive too.
    let mut g = ply::read_ply(dir.join("playbot_lod5.ply")).unwrap();
    g.labels = Some((0..g.len() as u32).map(|i| i % 7).collect());
    let out = tmp.join("labelled.ply");
    ply::write_ply(&out, &g).unwrap();
    assert_eq!(ply::read_ply(&out).unwrap().labels, g.labels);
    std::fs::remove_dir_all(&tmp).ok();
}

/// A valid little-endian file of `n` splats with the INRIA property order.
fn synthetic(n: usize, edit: impl Fn(usize, &mut [f32; 14])) -> Vec<u8> {
    let names = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"];
    let mut out = format!("ply\nformat binary_little_endian 1.0\nelement vertex {n}\n").into_bytes();
    for p in names {
        out.extend_from_slice(format!("property float {p}\n").as_bytes());
    }
    out.extend_from_slice(b"end_header\n");
    for i in 0..n {
        let mut rec = [i as f32, 0.0, 1.0, 0.1, 0.2, 0.3, 0.0, -2.0, -2.0, -2.0, 1.0, 0.0, 0.0, 0.0];
        edit(i, &mut rec);
        for v in rec {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

#[test]
fn truncated_files_report_what_is_missing() {
    let bytes = synthetic(10, |_, _| {});
    let cut = &bytes[..bytes.len() - 30];
    match ply::parse_ply(cut, InvalidSplats::Error) {
        Err(PlyError::Truncated { declared: 10, complete: 9, .. }) => {}
        other => panic!("expected Truncated, got {other:?}"),
    }
    // Cut inside the header.
    assert!(matches!(ply::parse_ply(&bytes[..40], InvalidSplats::Error), Err(PlyError::NotPly(_))));
    // A real file cut in half.
    if let Some(dir) = splat_dir() {
        let real = std::fs::read(dir.join("donut.ply")).unwrap();
        let e = ply::parse_ply(&real[..real.len() / 2], InvalidSplats::Error).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}

#[test]
fn wrong_vertex_counts_are_errors() {
    // Same-length header edit: "element vertex 5" -> 4 or 6.
    let with_count = |declared: u8| {
        let mut bytes = synthetic(5, |_, _| {});
        let pos = bytes.windows(16).position(|w| w == b"element vertex 5").unwrap();
        bytes[pos + 15] = b'0' + declared;
        bytes
    };
    match ply::parse_ply(&with_count(4), InvalidSplats::Error) {
        Err(PlyError::TrailingData { declared: 4, extra_bytes: 56 }) => {}
        other => panic!("expected TrailingData, got {other:?}"),
    }
    assert!(matches!(ply::parse_ply(&with_count(6), InvalidSplats::Error), Err(PlyError::Truncated { declared: 6, complete: 5, .. })));
}

#[test]
fn nan_values_name_the_splat_and_property() {
    let bytes = synthetic(6, |i, r| {
        if i == 3 {
            r[8] = f32::NAN; // scale_1
        }
    });
    match ply::parse_ply(&bytes, InvalidSplats::Error) {
        Err(PlyError::NotFinite { index: 3, property, .. }) => assert_eq!(property, "scale_1"),
        other => panic!("expected NotFinite, got {other:?}"),
    }
    let r = ply::parse_ply(&bytes, InvalidSplats::Drop).unwrap();
    assert_eq!((r.gaussians.len(), r.dropped), (5, 1));
    // Infinite positions are invalid; infinite opacity is not.
    let inf_pos = synthetic(2, |i, r| {
        if i == 1 {
            r[0] = f32::INFINITY;
        }
    });
    assert!(matches!(ply::parse_ply(&inf_pos, InvalidSplats::Error), Err(PlyError::NotFinite { index: 1, .. })));
    let inf_opacity = synthetic(2, |_, r| r[6] = f32::NEG_INFINITY);
    assert_eq!(ply::parse_ply(&inf_opacity, InvalidSplats::Error).unwrap().gaussians.len(), 2);
}

#[test]
fn zero_quaternions_are_errors_and_unnormalised_ones_are_kept() {
    let bytes = synthetic(4, |i, r| {
        if i == 2 {
            r[10..14].copy_from_slice(&[0.0; 4]);
        }
        if i == 1 {
            r[10..14].copy_from_slice(&[3.0, 0.0, 4.0, 0.0]);
        }
    });
    assert!(matches!(ply::parse_ply(&bytes, InvalidSplats::Error), Err(PlyError::ZeroQuaternion { index: 2 })));
    let r = ply::parse_ply(&bytes, InvalidSplats::Drop).unwrap();
    assert_eq!(r.dropped, 1);
    assert_eq!(r.gaussians.rotations[1], [3.0, 0.0, 4.0, 0.0], "stored as read, normalised on use");
}

#[test]
fn missing_properties_and_bad_sh_counts_are_errors() {
    let text = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
    assert!(matches!(ply::parse_ply(text.as_bytes(), InvalidSplats::Error), Err(PlyError::MissingProperty(_))));
    let mut t = String::from("ply\nformat ascii 1.0\nelement vertex 0\n");
    for p in
        ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "f_rest_0", "f_rest_1", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    {
        t += &format!("property float {p}\n");
    }
    t += "end_header\n";
    assert!(matches!(ply::parse_ply(t.as_bytes(), InvalidSplats::Error), Err(PlyError::BadShCount(2))));
    assert!(matches!(ply::parse_ply(b"hello", InvalidSplats::Error), Err(PlyError::NotPly(_))));
    let missing = ply::read_ply("/nonexistent/file.ply").unwrap_err();
    assert!(matches!(missing, PlyError::Io { .. }));
    // The message carries the cause; it is not also a source() that a report would print again.
    assert!(missing.to_string().starts_with("cannot read /nonexistent/file.ply: "), "{missing}");
    assert!(std::error::Error::source(&missing).is_none());
    let g = gsnav_renderer::GaussianSet::with_sh_degree(0);
    let unwritable = ply::write_ply("/nonexistent/out.ply", &g).unwrap_err();
    assert!(matches!(unwritable, PlyError::Write { .. }) && unwritable.to_string().starts_with("cannot write /nonexistent/out.ply: "), "{unwritable}");
}

/// An ASCII splat file declaring `count` vertices with the INRIA properties, then `body` verbatim.
fn ascii_splats(count: usize, body: &str) -> String {
    let props: String = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
        .iter()
        .fold(String::new(), |s, p| s + "property float " + p + "\n");
    format!("ply\nformat ascii 1.0\nelement vertex {count}\n{props}end_header\n{body}")
}

/// One ASCII row with the 14 values [`ascii_splats`] declares.
const ASCII_ROW: &str = "0 0 1 0.1 0.2 0.3 0 -2 -2 -2 1 0 0 0";

/// A row with more values than properties is an error naming the row, like one with fewer.
#[test]
fn ascii_row_with_an_extra_value_is_an_error_naming_the_row() {
    let text = ascii_splats(2, &format!("{ASCII_ROW}\n{ASCII_ROW} 9\n"));
    match ply::parse_ply(text.as_bytes(), InvalidSplats::Error) {
        Err(e @ PlyError::Ascii { index: 1, .. }) => assert!(e.to_string().contains("vertex 1: more than the 14 declared values"), "{e}"),
        other => panic!("expected Ascii {{ index: 1 }}, got {other:?}"),
    }
    let short = ascii_splats(1, "0 0 1 0.1 0.2 0.3 0 -2 -2 -2 1 0 0\n");
    assert!(matches!(ply::parse_ply(short.as_bytes(), InvalidSplats::Error), Err(PlyError::Ascii { index: 0, .. })), "too few is still refused");
}

/// Rows beyond the declared count, with no element after the vertices, are trailing data as in
/// binary; a final newline, blank or whitespace-only lines (or none at all) are not.
#[test]
fn ascii_rows_beyond_the_vertex_count_are_trailing_data() {
    let text = ascii_splats(1, &format!("{ASCII_ROW}\n{ASCII_ROW}\n"));
    match ply::parse_ply(text.as_bytes(), InvalidSplats::Error) {
        Err(e @ PlyError::TrailingData { declared: 1, extra_bytes }) => {
            assert_eq!(extra_bytes, ASCII_ROW.len());
            assert!(e.to_string().contains("after the 1 declared vertices"), "{e}");
        }
        other => panic!("expected TrailingData, got {other:?}"),
    }
    let junk = ascii_splats(1, &format!("{ASCII_ROW}\n\nend\n"));
    assert!(matches!(ply::parse_ply(junk.as_bytes(), InvalidSplats::Error), Err(PlyError::TrailingData { declared: 1, extra_bytes: 3 })));
    for ending in ["", "\n", "\r\n", "\n\n", "\n  \n\t\n", "\n \n"] {
        let ok = ascii_splats(1, &format!("{ASCII_ROW}{ending}"));
        let r = ply::parse_ply(ok.as_bytes(), InvalidSplats::Error).unwrap_or_else(|e| panic!("ending {ending:?}: {e}"));
        assert_eq!(r.gaussians.len(), 1, "ending {ending:?}");
    }
}

/// Counts no file can hold are truncated files, found before anything is allocated: a vertex
/// count whose byte size overflows (2^60 x 56 bytes wraps to 0, which a plain multiplication
/// would have taken for "fits"), one that would need terabytes, and in ASCII an element before
/// the vertices that claims more lines than the text has.
#[test]
fn impossible_counts_are_errors_not_panics_or_huge_allocations() {
    let with_header_count = |count: &str| {
        let bytes = synthetic(2, |_, _| {});
        let text = String::from_utf8_lossy(&bytes[..bytes.windows(10).position(|w| w == b"end_header").unwrap()]).into_owned();
        let body_start = text.len() + "end_header\n".len();
        let mut out = text.replace("element vertex 2", &format!("element vertex {count}")).into_bytes();
        out.extend_from_slice(b"end_header\n");
        out.extend_from_slice(&bytes[body_start..]);
        out
    };
    for count in ["1152921504606846976", "1000000000000"] {
        match ply::parse_ply(&with_header_count(count), InvalidSplats::Error) {
            Err(e @ PlyError::Truncated { .. }) => assert!(e.to_string().contains("truncated"), "{e}"),
            other => panic!("vertex count {count}: expected Truncated, got {other:?}"),
        }
    }
    let props: String = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
        .iter()
        .fold(String::new(), |s, p| s + "property float " + p + "\n");
    let ascii = |camera_count: &str| {
        format!(
            "ply\nformat ascii 1.0\nelement camera {camera_count}\nproperty float a\nelement vertex 1\n{props}end_header\n1\n0 0 1 0.1 0.2 0.3 0 -2 -2 -2 1 0 0 0\n"
        )
    };
    assert_eq!(ply::parse_ply(ascii("1").as_bytes(), InvalidSplats::Error).unwrap().gaussians.len(), 1, "the well-formed file reads");
    let huge = ascii("18446744073709551615");
    assert!(
        matches!(ply::parse_ply(huge.as_bytes(), InvalidSplats::Error), Err(PlyError::Truncated { declared: 1, complete: 0, .. })),
        "{:?}",
        ply::parse_ply(huge.as_bytes(), InvalidSplats::Error).err()
    );
}

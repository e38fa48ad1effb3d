//! Cases over frames of every format: cut at several lengths, wrong size, depth or channels,
//! NaN and inf, huge headers, directories, FIFOs and links, at the first, middle and last frame.

use crate::harness::*;
use std::path::Path;

pub fn frame_cases(c: &mut Vec<Case>) {
    for base in FORMATS {
        for which in ["first", "middle", "last"] {
            // Cut at several lengths.
            for (cut, keep) in [("half", 50usize), ("tenth", 10), ("most", 95)] {
                c.push(case(
                    &format!("frame/{base}/{which}/cut-{cut}"),
                    base,
                    FIT,
                    &["pass0/frame_", "frame "],
                    move |d| {
                        let f = spot(d, which);
                        truncate(&frame(d, base, f), |n| n * keep / 100);
                    },
                ));
            }
            c.push(case(
                &format!("frame/{base}/{which}/empty"),
                base,
                FIT,
                &["pass0/frame_", "empty"],
                move |d| {
                    let f = spot(d, which);
                    truncate(&frame(d, base, f), |_| 0);
                },
            ));
            c.push(case(
                &format!("frame/{base}/{which}/wrong-size"),
                base,
                FIT,
                &["pass0/frame_", "expected 20×15"],
                move |d| {
                    let f = spot(d, which);
                    let p = frame(d, base, f);
                    let v = vec![0.5f32; 21 * 15 * 3];
                    let fmt = lls::capture::frames::FrameFormat::parse(base).unwrap();
                    lls::capture::frames::write_encoded(&p, 21, 15, &v, fmt).unwrap();
                },
            ));
        }
        c.push(case(
            &format!("frame/{base}/directory"),
            base,
            FIT,
            &["pass0/frame_", "directory"],
            move |d| {
                let p = frame(d, base, spot(d, "first"));
                std::fs::remove_file(&p).unwrap();
                std::fs::create_dir(&p).unwrap();
            },
        ));
        c.push(case(
            &format!("frame/{base}/fifo"),
            base,
            FIT,
            &["pass0/frame_", "FIFO"],
            move |d| mkfifo(&frame(d, base, spot(d, "middle"))),
        ));
        c.push(case(
            &format!("frame/{base}/missing"),
            base,
            FIT,
            &["pass0/frame_", "not found"],
            move |d| std::fs::remove_file(frame(d, base, spot(d, "last"))).unwrap(),
        ));
        c.push(case(
            &format!("frame/{base}/dangling-link"),
            base,
            FIT,
            &["pass0/frame_", "link"],
            move |d| symlink(Path::new("nothing.png"), &frame(d, base, spot(d, "middle"))),
        ));
        c.push(case(
            &format!("frame/{base}/link-loop"),
            base,
            FIT,
            &["pass0/frame_", "symbolic links"],
            move |d| {
                let p = frame(d, base, spot(d, "first"));
                symlink(&p, &p)
            },
        ));
        c.push(case(
            &format!("frame/{base}/link-to-device"),
            base,
            FIT,
            &["pass0/frame_", "not a regular file"],
            move |d| symlink(Path::new("/dev/zero"), &frame(d, base, spot(d, "last"))),
        ));
        c.push(case(
            &format!("frame/{base}/garbage"),
            base,
            FIT,
            &["pass0/frame_", "frame "],
            move |d| std::fs::write(frame(d, base, spot(d, "first")), b"this is not an image at all").unwrap(),
        ));
    }
    // Wrong channels and depth.
    c.push(case("frame/png16/grey", "png16", FIT, &["pass0/frame_", "grey"], |d| {
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(20, 15)
            .save(frame(d, "png16", spot(d, "last")))
            .unwrap()
    }));
    c.push(case(
        "frame/png16/grey-middle",
        "png16",
        FIT,
        &["pass0/frame_", "grey"],
        |d| {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(20, 15)
                .save(frame(d, "png16", spot(d, "middle")))
                .unwrap()
        },
    ));
    c.push(case(
        "frame/png16/8-bit",
        "png16",
        FIT,
        &["pass0/frame_", "8-bit"],
        |d| {
            image::RgbImage::new(20, 15)
                .save(frame(d, "png16", spot(d, "first")))
                .unwrap()
        },
    ));
    c.push(case(
        "frame/png8/16-bit",
        "png8",
        FIT,
        &["pass0/frame_", "16-bit"],
        |d| write_png_rgb16(&frame(d, "png8", spot(d, "middle")), 20, 15),
    ));
    c.push(case(
        "frame/png8/grey-alpha",
        "png8",
        FIT,
        &["pass0/frame_", "grey"],
        |d| {
            image::GrayAlphaImage::new(20, 15)
                .save(frame(d, "png8", spot(d, "last")))
                .unwrap()
        },
    ));
    c.push(case("frame/jpeg/grey", "jpeg", FIT, &["pass0/frame_", "grey"], |d| {
        image::GrayImage::new(20, 15)
            .save(frame(d, "jpeg", spot(d, "first")))
            .unwrap()
    }));
    c.push(case(
        "frame/jpeg/png-inside",
        "jpeg",
        FIT,
        &["pass0/frame_", "not a JPEG"],
        |d| {
            let p = frame(d, "jpeg", spot(d, "last"));
            image::RgbImage::new(20, 15)
                .save_with_format(&p, image::ImageFormat::Png)
                .unwrap()
        },
    ));
    c.push(case("frame/jpeg/no-eoi", "jpeg", FIT, &["pass0/frame_", "EOI"], |d| {
        truncate(&frame(d, "jpeg", spot(d, "middle")), |n| n - 2)
    }));
    c.push(case(
        "frame/tiff16/8-bit",
        "tiff16",
        FIT,
        &["pass0/frame_", "8-bit"],
        |d| {
            let p = frame(d, "tiff16", spot(d, "last"));
            image::RgbImage::new(20, 15)
                .save_with_format(&p, image::ImageFormat::Tiff)
                .unwrap()
        },
    ));
    c.push(case("frame/exr/grey", "exr", FIT, &["pass0/frame_", "grey"], |d| {
        let p = frame(d, "exr", spot(d, "first"));
        // The EXR encoder writes RGB(A) only: a grey frame is an 8-bit PNG here.
        image::GrayImage::new(20, 15)
            .save_with_format(&p, image::ImageFormat::Png)
            .unwrap();
    }));
    for (name, v) in [
        ("nan", f32::NAN),
        ("inf", f32::INFINITY),
        ("minus-inf", f32::NEG_INFINITY),
    ] {
        c.push(case(
            &format!("frame/exr/{name}"),
            "exr",
            FIT,
            &["pass0/frame_", "finite"],
            move |d| {
                for f in 0..frame_count(d) {
                    write_exr_rgb(
                        &frame(d, "exr", f),
                        20,
                        15,
                        if f == spot(d, "middle") { v } else { 0.3 },
                    );
                }
            },
        ));
    }
    // Huge headers: the header declares an enormous image (never allocated).
    c.push(case("frame/png16/huge-header", "png16", FIT, &["pass0/frame_"], |d| {
        let p = frame(d, "png16", spot(d, "middle"));
        let mut b = std::fs::read(&p).unwrap();
        b[16..24].copy_from_slice(&[0, 0x01, 0x86, 0xA0, 0, 0x01, 0x86, 0xA0]);
        std::fs::write(&p, b).unwrap();
    }));
    c.push(case(
        "frame/jpeg/huge-header",
        "jpeg",
        FIT,
        &["pass0/frame_", "65535×65535"],
        |d| {
            let p = frame(d, "jpeg", spot(d, "first"));
            let mut b = std::fs::read(&p).unwrap();
            let k = b.windows(2).position(|w| w == [0xFF, 0xC0]).expect("SOF0");
            b[k + 5..k + 9].copy_from_slice(&[0xFF, 0xFF, 0xFF, 0xFF]);
            std::fs::write(&p, b).unwrap();
        },
    ));
    c.push(case("frame/png16/huge-chunk", "png16", FIT, &["pass0/frame_"], |d| {
        // A chunk that claims 2 GB after the header.
        let p = frame(d, "png16", spot(d, "middle"));
        let mut b = std::fs::read(&p).unwrap();
        b.truncate(33);
        b.extend_from_slice(&[0x7F, 0xFF, 0xFF, 0xFF, b't', b'E', b'X', b't', 1, 2, 3]);
        b.extend_from_slice(&[0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82]);
        std::fs::write(&p, b).unwrap();
    }));
    c.push(case("frame/jpeg/huge-segment", "jpeg", FIT, &["pass0/frame_"], |d| {
        let p = frame(d, "jpeg", spot(d, "last"));
        let mut b = std::fs::read(&p).unwrap();
        b.truncate(2);
        b.extend_from_slice(&[0xFF, 0xE1, 0xFF, 0xFF, 0, 0, 0xFF, 0xD9]);
        std::fs::write(&p, b).unwrap();
    }));
}

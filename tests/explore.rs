use lls::capture::Capture;
use lls::fit::{fit_capture, FitSettings};
use lls::simulate::{simulate, SimSettings, TestCard};

#[test]
fn explore() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let mut s = SimSettings::default();
    if std::env::var("NOISY").is_ok() {
        s.noise_rel = 0.01;
        s.format = lls::capture::frames::FrameFormat::Png8;
        s.response = lls::capture::Response::Srgb;
    }
    let t = std::time::Instant::now();
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    eprintln!("simulate {:.1}s", t.elapsed().as_secs_f64());
    let cap = Capture::load(&scan).unwrap();
    let t = std::time::Instant::now();
    let out = fit_capture(&cap, &FitSettings::default(), &|_, _| {}).unwrap();
    eprintln!("fit {:.1}s {:?}", t.elapsed().as_secs_f64(), out.report);
    let scores = lls::evaluate::score_materials(&sim.truth, &out.maps, &sim.material_id, &sim.material_names);
    eprintln!("{}", lls::evaluate::format_scores(&scores));
    eprintln!("psnr {:?}", lls::evaluate::relit_psnr(&sim.truth, &out.maps, &lls::evaluate::novel_lights()));
}

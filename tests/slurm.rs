//! Issue 25 §2: `lls plan` for real on a one-node Slurm cluster (munged, slurmctld and slurmd on
//! 127.0.0.1, configured by this test in a temporary folder): two captures planned as one job
//! array of tiles and a merge each; the merged maps equal a single-process fit bit for bit, a
//! corrupted frame fails its capture's tasks and merge (reported by `lls plan --status`, exit
//! status 1) while the other capture completes. Without Slurm (or without root) that test skips
//! with one line saying why; the scripts' own checks need no Slurm.

use crate::common::files;

use lls::maps::Maps;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Runs `lls args…` in `dir`: whether it succeeded, and its stdout then stderr.
fn lls_in(dir: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

fn ok_in(dir: &Path, args: &[&str]) -> String {
    let (ok, text) = lls_in(dir, args);
    assert!(ok, "lls {}: {text}", args.join(" "));
    text
}

/// A small capture (64×48, two passes) simulated into `dir/name`.
fn simulate(dir: &Path, name: &str) {
    ok_in(
        dir,
        &[
            "simulate", "--out", name, "--size", "64x48", "--step", "2", "--beta", "15", "--beta", "-15",
        ],
    );
}

fn assert_identical(a: &Maps, b: &Maps) {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let bits3 = |v: &[[f32; 3]]| v.iter().flat_map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits3(&a.material.rho_d), bits3(&b.material.rho_d), "rho_d");
    assert_eq!(bits3(&a.material.rho_s), bits3(&b.material.rho_s), "rho_s");
    assert_eq!(bits(&a.material.alpha), bits(&b.material.alpha), "alpha");
    assert_eq!(bits(&a.residual), bits(&b.residual), "residual");
    assert_eq!(a.mask, b.mask, "mask");
    assert_eq!(a.normal.as_deref().map(bits3), b.normal.as_deref().map(bits3), "normal");
}

#[test]
fn plan_writes_portable_scripts_and_reports_a_job_not_yet_submitted() {
    let d = tempfile::tempdir().unwrap();
    simulate(d.path(), "scan");
    let text = ok_in(
        d.path(),
        &[
            "plan",
            "scan",
            "--tiles",
            "4x2",
            "--out",
            "maps",
            "--slurm",
            "job",
            "--partition",
            "batch",
            "--account",
            "museum",
        ],
    );
    assert!(text.contains("8 tasks"), "{text}");
    let read = |f: &str| std::fs::read_to_string(d.path().join("job").join(f)).unwrap();
    let (array, merge, submit) = (read("array.sh"), read("merge-0.sh"), read("submit.sh"));
    assert!(array.contains("#SBATCH --array=0-7\n"), "{array}");
    assert!(
        array.contains("7) SCAN='scan'; OUT='maps.tiles/48_24_16_24'; TILE=48,24,16,24 ;;"),
        "{array}"
    );
    for s in [&array, &merge] {
        assert!(
            s.contains("#SBATCH --partition=batch\n") && s.contains("#SBATCH --account=museum\n"),
            "{s}"
        );
        assert!(s.contains("LLS='lls'\n"), "{s}");
        assert!(s.contains("#SBATCH --mem=") && s.contains("#SBATCH --time="), "{s}");
    }
    assert!(
        merge.contains("--out 'maps'") && merge.contains("'maps.tiles/0_0_16_24'"),
        "{merge}"
    );
    assert!(submit.contains("--dependency=afterok:${array} "), "{submit}");
    // Nothing of this machine: no absolute path, no temporary folder.
    let tmp = d.path().to_string_lossy().to_string();
    for s in [&array, &merge, &submit] {
        assert!(!s.contains(&tmp), "{s}");
    }
    // Not submitted: every tile pending, nothing failed (exit status 0).
    let status = ok_in(d.path(), &["plan", "--status", "job"]);
    assert!(
        status.contains("tiles 0 done, 0 failed, 8 pending; merge pending"),
        "{status}"
    );
    // The job folder is an output: not written again, nor over the capture.
    let (ok, text) = lls_in(d.path(), &["plan", "scan", "--out", "maps", "--slurm", "job"]);
    assert!(!ok && text.contains("already exists"), "{text}");
    let (ok, text) = lls_in(d.path(), &["plan", "scan", "--out", "maps", "--slurm", "scan/job"]);
    assert!(!ok && text.contains("--slurm"), "{text}");
}

/// The daemons of a one-node cluster, killed (by their ids) when dropped.
struct Cluster {
    children: Vec<Child>,
    conf: PathBuf,
}

impl Drop for Cluster {
    /// SIGTERM first (slurmctld then stops its own helpers, slurmd its job steps), SIGKILL after 10 s.
    fn drop(&mut self) {
        for c in self.children.iter_mut().rev() {
            let _ = Command::new("kill").arg(c.id().to_string()).status();
            let t0 = Instant::now();
            while matches!(c.try_wait(), Ok(None)) && t0.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Why the cluster test cannot run here, if it cannot.
fn missing_slurm() -> Option<String> {
    for tool in ["sbatch", "squeue", "sinfo", "slurmctld", "slurmd", "munged"] {
        let found = std::env::var_os("PATH")
            .map(|p| {
                std::env::split_paths(&p)
                    .chain([PathBuf::from("/usr/sbin")])
                    .any(|d| d.join(tool).is_file())
            })
            .unwrap_or(false);
        if !found {
            return Some(format!("{tool} not found (apt-get install slurm-wlm munge)"));
        }
    }
    let uid = Command::new("id").arg("-u").output().ok()?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Some("not root: the test's slurmd must run jobs as this user".into());
    }
    None
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn daemon(program: &str, args: &[&str], conf: &Path, log: &Path) -> Child {
    let path = ["/usr/sbin", "/usr/bin"]
        .iter()
        .map(|d| Path::new(d).join(program))
        .find(|p| p.is_file());
    Command::new(path.unwrap_or_else(|| PathBuf::from(program)))
        .args(args)
        .env("SLURM_CONF", conf)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(log.with_extension("out")).unwrap())
        .stderr(Stdio::from(std::fs::File::create(log.with_extension("err")).unwrap()))
        .spawn()
        .unwrap()
}

/// munged, slurmctld and slurmd on 127.0.0.1, state under `root`; returns once the node is idle.
fn start_cluster(root: &Path) -> Cluster {
    let munge = root.join("munge");
    std::fs::create_dir_all(&munge).unwrap();
    let key: Vec<u8> = (0..1024u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
    std::fs::write(munge.join("key"), key).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(munge.join("key"), std::fs::Permissions::from_mode(0o600)).unwrap();
    std::fs::set_permissions(&munge, std::fs::Permissions::from_mode(0o755)).unwrap();
    let sock = munge.join("sock");
    let p = |s: &str| root.join(s).to_string_lossy().into_owned();
    let mem_mb = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| m.split_whitespace().nth(1).and_then(|k| k.parse::<u64>().ok()))
        .map_or(2048, |kb| kb / 1024 / 2);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let conf = root.join("slurm.conf");
    std::fs::create_dir_all(root.join("state")).unwrap();
    std::fs::create_dir_all(root.join("spool")).unwrap();
    let text = format!(
        "ClusterName=llstest\nSlurmctldHost=localhost(127.0.0.1)\nSlurmctldPort={}\nSlurmdPort={}\n\
         AuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\nSlurmUser=root\nSlurmdUser=root\n\
         StateSaveLocation={}\nSlurmdSpoolDir={}\nSlurmctldPidFile={}\nSlurmdPidFile={}\n\
         SlurmctldLogFile={}\nSlurmdLogFile={}\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
         SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\nSchedulerType=sched/backfill\n\
         AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\n\
         JobAcctGatherType=jobacct_gather/none\nMpiDefault=none\nReturnToService=2\n\
         NodeName=llsnode NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN\n\
         PartitionName=test Nodes=llsnode Default=YES MaxTime=INFINITE State=UP\n",
        free_port(),
        free_port(),
        sock.display(),
        p("state"),
        p("spool"),
        p("slurmctld.pid"),
        p("slurmd.pid"),
        p("slurmctld.log"),
        p("slurmd.log"),
    );
    std::fs::write(&conf, text).unwrap();
    let s = |x: &Path| x.to_string_lossy().into_owned();
    let mut cluster = Cluster {
        children: Vec::new(),
        conf: conf.clone(),
    };
    let munged_args = [
        "-F".to_string(),
        "--force".into(),
        format!("--key-file={}", s(&munge.join("key"))),
        format!("--socket={}", s(&sock)),
        format!("--pid-file={}", s(&munge.join("pid"))),
        format!("--log-file={}", s(&munge.join("log"))),
        format!("--seed-file={}", s(&munge.join("seed"))),
    ];
    let munged_args: Vec<&str> = munged_args.iter().map(String::as_str).collect();
    cluster
        .children
        .push(daemon("munged", &munged_args, &conf, &munge.join("munged")));
    wait_for(|| sock.exists(), "munged's socket", root);
    cluster
        .children
        .push(daemon("slurmctld", &["-D", "-c", "-i"], &conf, &root.join("ctld")));
    cluster
        .children
        .push(daemon("slurmd", &["-D", "-N", "llsnode"], &conf, &root.join("d")));
    wait_for(
        || slurm_out(&cluster.conf, "sinfo", &["-h", "-o", "%t"]).trim() == "idle",
        "the node to be idle",
        root,
    );
    cluster
}

fn slurm_out(conf: &Path, cmd: &str, args: &[&str]) -> String {
    Command::new(cmd)
        .args(args)
        .env("SLURM_CONF", conf)
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default()
}

fn wait_for(mut done: impl FnMut() -> bool, what: &str, root: &Path) {
    let t0 = Instant::now();
    while !done() {
        if t0.elapsed() > Duration::from_secs(60) {
            let log = |f: &str| std::fs::read_to_string(root.join(f)).unwrap_or_default();
            panic!(
                "timed out waiting for {what}\nslurmctld.log:\n{}\nslurmd.log:\n{}",
                log("slurmctld.log"),
                log("slurmd.log")
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn a_plan_runs_on_a_one_node_cluster_and_a_corrupt_capture_fails_alone() {
    if let Some(why) = missing_slurm() {
        println!("skipping: {why}");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let w = d.path();
    simulate(w, "scan/a");
    files::copy_dir(&w.join("scan/a"), &w.join("scan/b"));
    // b's frame 99 of its first pass cut short: every tile of b reads it.
    let frame = w.join("scan/b/pass0/frame_0099.png");
    std::fs::OpenOptions::new()
        .write(true)
        .open(&frame)
        .unwrap()
        .set_len(200)
        .unwrap();
    let lls = env!("CARGO_BIN_EXE_lls");
    ok_in(w, &["fit", "scan/a", "--out", "whole-a", "--quiet"]);
    ok_in(
        w,
        &[
            "plan",
            "scan",
            "--tiles",
            "2x2",
            "--out",
            "maps",
            "--slurm",
            "job",
            "--cpus-per-task",
            "1",
            "--lls",
            lls,
        ],
    );
    let cluster = start_cluster(&w.join("cluster"));
    let t0 = Instant::now();
    let submit = Command::new(w.join("job/submit.sh"))
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .unwrap();
    assert!(submit.status.success(), "{}", String::from_utf8_lossy(&submit.stderr));
    // Until none of the job's ids is queued or running (squeue every 0.2 s: `submit.sh --wait`'s
    // `sbatch --wait` polls at 2, 10 and 42 s).
    let ids = std::fs::read_to_string(w.join("job/ids")).unwrap();
    let ids: Vec<&str> = ids.lines().filter_map(|l| l.split_whitespace().last()).collect();
    let list = ids.join(",");
    let args = [
        "-h",
        "-r",
        "-t",
        "PENDING,RUNNING,CONFIGURING,COMPLETING",
        "-o",
        "%i",
        "-j",
        &list,
    ];
    wait_for(
        || slurm_out(&cluster.conf, "squeue", &args).trim().is_empty(),
        "the job",
        &w.join("cluster"),
    );
    println!("the job ran in {:.1} s", t0.elapsed().as_secs_f64());
    let status = Command::new(lls)
        .args(["plan", "--status", "job"])
        .current_dir(w)
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout).into_owned() + &String::from_utf8_lossy(&status.stderr);
    assert!(!status.status.success(), "{text}");
    assert!(
        text.contains("a (scan/a): tiles 4 done, 0 failed, 0 pending; merge done"),
        "{text}"
    );
    assert!(
        text.contains("b (scan/b): tiles 0 done, 4 failed, 0 pending; merge failed"),
        "{text}"
    );
    assert!(
        text.contains("frame_0099.png") && text.contains("1 of 2 capture(s) failed"),
        "{text}"
    );
    let read = |p: &str| lls::maps::io::read_maps(&w.join(p)).unwrap();
    assert_identical(&read("maps/a"), &read("whole-a"));
    assert!(!w.join("maps/b").exists());
    // Every tile's peak memory within what its task asked for.
    let array = std::fs::read_to_string(w.join("job/array.sh")).unwrap();
    let mem_mb: f64 = array
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --mem=")?.strip_suffix('M')?.parse().ok())
        .unwrap();
    for e in std::fs::read_dir(w.join("maps.tiles/a")).unwrap() {
        let peak = lls::maps::report::read(&e.unwrap().path())
            .unwrap()
            .peak_rss_mb
            .unwrap();
        assert!(peak > 0.0 && peak <= mem_mb, "peak {peak} MB against --mem={mem_mb}M");
    }
}

//! Pictures of runs: `sim --replay`, `sim --snapshot`, `table --plot`, and a replay played in
//! headless Chromium.
//!
//! The browser test needs Debian's `chromium` (`apt-get install chromium`). Without it the
//! test prints a SKIPPED line and passes — unless `DCMRTA_REQUIRE_CHROMIUM=1` is set, as CI
//! does, which makes it fail instead. `DCMRTA_CHROMIUM=/path/to/chromium` picks another
//! binary.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dcmrta_viz::palette::{self, Rgb};

use super::{check_error, dcmrta, stderr, temp};

/// Decodes a PNG into (width, height, RGB bytes).
fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let rgb = buf[..info.buffer_size()].chunks(channels).flat_map(|p| [p[0], p[1], p[2]]).collect();
    (info.width, info.height, rgb)
}

/// Pixels within ±3 per channel of `c`, inside the box `(x, y, w, h)`.
fn count(image: &(u32, u32, Vec<u8>), area: (u32, u32, u32, u32), c: Rgb) -> usize {
    let (width, height, rgb) = image;
    let (x0, y0) = (area.0.min(*width), area.1.min(*height));
    let (x1, y1) = ((area.0 + area.2).min(*width), (area.1 + area.3).min(*height));
    let near = |a: u8, b: u8| a.abs_diff(b) <= 3;
    let mut n = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 3 * (y as usize * *width as usize + x as usize);
            if near(rgb[i], c.0) && near(rgb[i + 1], c.1) && near(rgb[i + 2], c.2) {
                n += 1;
            }
        }
    }
    n
}

fn robot_pixels(image: &(u32, u32, Vec<u8>), area: (u32, u32, u32, u32)) -> usize {
    [palette::IDLE, palette::TO_PICKUP, palette::TO_DROP]
        .iter()
        .map(|&c| count(image, area, c))
        .sum()
}

fn blocked_cells(layout: &str) -> usize {
    let layout = dcmrta_layout::builtin(layout).unwrap();
    layout.kinds().iter().filter(|k| **k == dcmrta_layout::CellKind::Blocked).count()
}

#[test]
fn replay_and_snapshot_files() {
    let (html, png, svg) = (temp("run.html"), temp("snap.png"), temp("snap.svg"));
    let o = dcmrta(&[
        "sim",
        "--layout",
        "A",
        "--robots",
        "10",
        "--tasks",
        "60",
        "--seed",
        "3",
        "--replay",
        html.to_str().unwrap(),
        "--snapshot",
        "20.2",
        "--png",
        png.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("snapshot at t = 20.0 s"), "the nearest frame of 0.5 s steps: {err}");
    assert!(err.contains("replay: "), "{err}");

    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.starts_with("<!DOCTYPE html>"));
    assert!(page.contains("layout A · astar · mpdm · 10 robots · 60 tasks (queue 10) · seed 3"));
    for banned in ["http://", "https://", "src="] {
        assert!(!page.contains(banned), "the replay must be self-contained: {banned}");
    }
    assert!(page.len() < 1_000_000, "{} bytes", page.len());

    let image = decode_png(&png);
    let all = (0, 0, image.0, image.1);
    assert!(count(&image, all, palette::BLOCKED) > blocked_cells("A") * 144 * 8 / 10);
    assert!(robot_pixels(&image, all) > 10 * 20);
    assert!(count(&image, all, palette::QUEUE_PICKUP) > 20);

    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("t = 20.0 s"),
        "{}",
        &svg[..200.min(svg.len())]
    );

    // The continuous modes draw the simulated positions with the motion radius.
    let png = temp("snap-orca.png");
    let o = dcmrta(&[
        "sim",
        "--layout",
        "C",
        "--nav",
        "orca",
        "--robots",
        "6",
        "--tasks",
        "8",
        "--snapshot",
        "t=5",
        "--png",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let image = decode_png(&png);
    assert!(robot_pixels(&image, (0, 0, image.0, image.1)) > 6 * 20);
}

#[test]
fn table_plot_files() {
    let (svg, png) = (temp("table.svg"), temp("table.png"));
    for path in [&svg, &png] {
        let o = dcmrta(&[
            "table",
            "--robots",
            "2,4",
            "--seeds",
            "1..3",
            "--tasks",
            "20",
            "--layouts",
            "Direct,B",
            "--plot",
            path.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in ["Direct", "B", "4 robots", "MPDM", "RBTS", "% improvement of RBTS over MPDM"] {
        assert!(text.contains(label), "{label}");
    }
    let image = decode_png(&png);
    let all = (0, 0, image.0, image.1);
    assert!(
        count(&image, all, palette::SERIES[0]) > 2_000
            && count(&image, all, palette::SERIES[1]) > 2_000
    );
}

#[test]
fn picture_errors() {
    let html = temp("err.html");
    let h = html.to_str().unwrap();
    let short = ["sim", "--layout", "D", "--robots", "2", "--tasks", "3"];
    fn with<'a>(short: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        [short, extra].concat()
    }
    check_error(
        &with(&short, &["--snapshot", "100000", "--png", h]),
        "--snapshot 100000 s is after the end of the run",
    );
    assert!(!html.exists(), "a failed picture leaves no file behind");
    check_error(&with(&short, &["--snapshot", "-1", "--png", h]), "--snapshot -1 is not a time");
    check_error(
        &with(&short, &["--snapshot", "3"]),
        "--snapshot needs --png FILE and/or --svg FILE",
    );
    check_error(&with(&short, &["--png", h]), "--png and --svg draw a --snapshot TIME");
    check_error(
        &with(&short, &["--replay", h, "--frame-interval", "0"]),
        "--frame-interval 0 is not usable",
    );
    check_error(
        &with(&short, &["--replay", "/nonexistent-dir/run.html"]),
        "/nonexistent-dir/run.html: ",
    );
    check_error(
        &with(&short, &["--snapshot", "1", "--svg", "/nonexistent-dir/s.svg"]),
        "/nonexistent-dir/s.svg: ",
    );
    let table = ["table", "--robots", "2", "--seeds", "1", "--tasks", "5", "--layouts", "A"];
    check_error(
        &[&table[..], &["--plot", "t.pdf"]].concat(),
        "--plot t.pdf: unknown picture format, expected a file ending in .svg or .png",
    );
    check_error(
        &[&table[..], &["--plot", "/nonexistent-dir/t.svg"]].concat(),
        "/nonexistent-dir/t.svg: ",
    );
}

/// Where Chromium is, if it is installed.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("DCMRTA_CHROMIUM").filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|dir| ["chromium", "chromium-browser"].map(|name| dir.join(name)))
        .find(|p| p.is_file())
}

/// Runs `check` with Chromium's path and a work directory; when Chromium is missing, says
/// the check was skipped (or fails when `DCMRTA_REQUIRE_CHROMIUM=1`, as in CI) and returns
/// `None`.
pub(super) fn with_chromium<T>(check: impl FnOnce(&Path, &Path) -> T) -> Option<T> {
    let Some(bin) = chromium() else {
        let required = std::env::var("DCMRTA_REQUIRE_CHROMIUM").is_ok_and(|v| v == "1");
        assert!(!required, "DCMRTA_REQUIRE_CHROMIUM=1 but chromium was not found on PATH");
        // Written past the test harness's capture, so that the skip is seen.
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED: chromium not found; install Debian's chromium to run the browser check"
        );
        return None;
    };
    let work = temp("browser.html").parent().unwrap().to_path_buf();
    Some(check(&bin, &work))
}

/// Runs headless Chromium with `args` on a fresh profile; returns its standard output.
pub(super) fn run_chromium(bin: &Path, work: &Path, args: &[String]) -> String {
    static RUNS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let profile = work.join(format!("profile-{n}"));
    let _ = std::fs::remove_dir_all(&profile);
    std::fs::create_dir_all(&profile).unwrap();
    let (out_path, err_path) =
        (work.join(format!("chromium-{n}.out")), work.join(format!("chromium-{n}.err")));
    let mut child = Command::new(bin)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap_or_else(|e| panic!("{}: {e}", bin.display()));
    let deadline = Instant::now() + Duration::from_secs(90);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "chromium did not finish in 90 s: {}",
                std::fs::read_to_string(&err_path).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let _ = std::fs::remove_dir_all(&profile);
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    assert!(status.success(), "chromium {args:?} failed ({status}): {err}");
    std::fs::read_to_string(&out_path).unwrap()
}

/// The attributes of the dumped page's `<html>` element.
fn html_attribute(dom: &str, name: &str) -> Option<String> {
    let start = dom.find("<html")?;
    let tag = &dom[start..start + dom[start..].find('>')?];
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let value = &tag[at..at + tag[at..].find('"')?];
    Some(
        value
            .replace("&quot;", "\"")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&amp;", "&"),
    )
}

fn file_url(path: &Path, fragment: &str) -> String {
    let abs = std::fs::canonicalize(path).unwrap();
    format!("file://{}#{fragment}", abs.display())
}

/// Opens a replay in headless Chromium at t = 20 s (paused), screenshots it, and checks that
/// the page drew the layout, the robots and the queue at the asked time without errors; then
/// breaks the page's data and checks that the error is seen.
#[test]
fn replay_plays_in_headless_chromium() {
    with_chromium(replay_plays_in);
}

fn replay_plays_in(bin: &Path, work: &Path) {
    let started = Instant::now();
    let html = temp("browser.html");
    let o = dcmrta(&[
        "sim",
        "--layout",
        "A",
        "--robots",
        "10",
        "--tasks",
        "40",
        "--seed",
        "5",
        "--replay",
        html.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let url = file_url(&html, "t=20&paused");

    let dom = run_chromium(
        bin,
        work,
        &["--virtual-time-budget=2000".into(), "--dump-dom".into(), url.clone()],
    );
    let attr = |name: &str| {
        html_attribute(&dom, name)
            .unwrap_or_else(|| panic!("no data-{name} in the page: {}", &dom[..dom.len().min(600)]))
    };
    assert_eq!(attr("data-errors"), "", "the page logged errors");
    assert_eq!(attr("data-ready"), "1");
    assert_eq!(attr("data-time"), "20.00", "the #t=20 fragment jumps to 20 s");
    assert_eq!(attr("data-playing"), "0", "the #paused fragment pauses");
    assert_eq!(attr("data-robots"), "10");
    assert!(attr("data-queued").parse::<usize>().unwrap() > 0);
    let rect: Vec<u32> = attr("data-canvas").split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(rect[2..], [768, 768], "64 cells of 12 px: {rect:?}");

    let shot = work.join("browser.png");
    let _ = std::fs::remove_file(&shot);
    run_chromium(
        bin,
        work,
        &[
            "--virtual-time-budget=2000".into(),
            "--window-size=1100,1000".into(),
            format!("--screenshot={}", shot.display()),
            url,
        ],
    );
    let image = decode_png(&shot);
    let canvas = (rect[0], rect[1], rect[2], rect[3]);
    let blocked = count(&image, canvas, palette::BLOCKED);
    let robots = robot_pixels(&image, canvas);
    let queued = count(&image, canvas, palette::QUEUE_PICKUP);
    assert!(blocked > blocked_cells("A") * 144 * 8 / 10, "shelves drawn: {blocked} px");
    assert!(robots > 10 * 20, "robots drawn: {robots} px");
    assert!(queued > 20, "queued pickups drawn: {queued} px");
    // Outside the map (the legend swatches) the robot colours also appear; inside it only
    // robots have them, so the count above is the robots'.

    // A page whose script fails reports it.
    let page = std::fs::read_to_string(&html).unwrap();
    let broken = work.join("broken.html");
    std::fs::write(&broken, page.replacen("\"positions\":\"", "\"positions\":\"!!", 1)).unwrap();
    let dom = run_chromium(bin, work, &["--dump-dom".into(), file_url(&broken, "paused")]);
    let errors = html_attribute(&dom, "data-errors").unwrap();
    assert!(!errors.is_empty(), "a broken page must record its error");
    let _ = writeln!(
        std::io::stderr(),
        "browser check: {blocked} shelf px, {robots} robot px, {queued} queued-pickup px; broken page reported '{errors}'; {:.1} s",
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn learning_curve_plot() {
    let log = temp("curve.csv");
    std::fs::write(&log, "iteration,mean_ttd,loss\n0,14.2,0.9\n10,,0.7\n20,13.0,0.55\n").unwrap();
    let svg = temp("curve.svg");
    let o = dcmrta(&["plot", "curve", log.to_str().unwrap(), "--out", svg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in ["mean_ttd", "loss", "iteration", "learning curve"] {
        assert!(text.contains(label), "{label}");
    }
    let png = temp("curve.png");
    let o = dcmrta(&[
        "plot",
        "curve",
        log.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
        "--title",
        "A",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h, _) = decode_png(&png);
    assert!(w >= 800 && h >= 400, "{w}×{h}");

    check_error(
        &["plot", "curve", log.to_str().unwrap(), "--out", "/tmp/x.gif"],
        "must end in .svg or .png",
    );
    std::fs::write(&log, "iteration,mean_ttd\n0,14.2\n1,oops\n").unwrap();
    check_error(
        &["plot", "curve", log.to_str().unwrap(), "--out", svg.to_str().unwrap()],
        "curve.csv:3: column 'mean_ttd': 'oops' is not a finite number",
    );
}

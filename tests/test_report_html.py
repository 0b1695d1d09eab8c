"""The HTML report (forgepath.report_html), opened in a real headless Chromium.

A small report folder is built the way ``forgepath run`` lays it out (plan/, one folder per
controller, comparison.json) with PNG plots drawn here and one real video rendered by
forgepath.control.simulation.video; and ``forgepath run`` writes real ones (one with its robustness sweep,
``--sweep``). Chromium loads index.html from disk: every image must decode, the video's
metadata must load, and the screenshot must show a page. Chromium comes from the system
set-up script (scripts/system-packages.sh); without it these tests fail, they do not skip.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from tiny_press import SCENARIO as TINY_PRESS  # noqa: E402
from video_frames import read_video, synthetic_motion  # noqa: E402

import forgepath.robots as fr  # noqa: E402
from forgepath.control.cell.cell import build_cell  # noqa: E402
from forgepath.control.simulation.video import CameraView, render_video  # noqa: E402
from forgepath.report_html import write_html_report  # noqa: E402

CHROMIUM_TIMEOUT_S = 90
HOSTILE = 'casting <script>alert("x")</script> & "quotes"'

# Appended to a copy of index.html (the report itself has no script): after load, it writes
# into the DOM whether every image decoded and whether each video's metadata loaded.
PROBE = """
<script>
function probe() {
  const images = Array.from(document.images);
  const videos = Array.from(document.querySelectorAll("video"));
  const out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({
    images: images.map(i => ({src: i.getAttribute("src"), complete: i.complete, width: i.naturalWidth})),
    videos: videos.map(v => ({src: v.getAttribute("src"), readyState: v.readyState, duration: v.duration,
                              width: v.videoWidth, error: v.error ? v.error.code : null})),
  });
  document.body.appendChild(out);
}
function whenLoaded() {
  const videos = Array.from(document.querySelectorAll("video"));
  Promise.all(videos.map(v => v.readyState >= 1 ? null : new Promise(done => {
    v.addEventListener("loadedmetadata", done); v.addEventListener("error", done); v.load();
  }))).then(probe);
}
window.addEventListener("load", whenLoaded);
</script>
"""


@pytest.fixture(scope="module")
def chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    pytest.fail("chromium is not installed: run the system set-up script, sh scripts/system-packages.sh "
                "(it installs Debian's chromium for this browser test)")  # fmt: skip


def _plot(path: Path, title: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    fig, ax = plt.subplots(figsize=(5, 3), dpi=60)
    ax.plot(np.cumsum(rng.normal(size=200)))
    ax.set_title(title)
    fig.savefig(path)
    plt.close(fig)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("report") / "deburr_casting"
    (folder / "plan").mkdir(parents=True)
    for i, name in enumerate(("tool_path", "joint_position", "extra_plot")):
        _plot(folder / "plan" / f"{name}.png", name, i)
    summary = {
        "scenario": HOSTILE, "robot": "smec6", "duration_s": 2.0, "within_limits": True,
        "segments": [{"name": "approach", "type": "move", "t_start_s": 0.0, "t_end_s": 1.2,
                      "limits_reached": {"velocity": ["joint1"]}},
                     {"name": "descend <fast>", "type": "line", "t_start_s": 1.2, "t_end_s": 2.0, "limits_reached": {}}],
        "protective_stops": {"stops_checked": 281, "min_clearance_m": 0.01007, "closest_pair": ["tool", "obstacle <wall>"],
                             "t_s": 0.29, "joint_range_margin_deg": 35.2, "problems": []},
        "slowed_for_stops": [{"segment": "approach", "linear_m_s": 5.41, "angular_deg_s": 387.2,
                              "problem": "a protective stop at t = 0.290 s would make tool and obstacle <ram> collide"}],
    }  # fmt: skip
    (folder / "plan" / "summary.json").write_text(json.dumps(summary))
    comparison = {}
    for k, controller in enumerate(("hybrid", "pid")):
        (folder / controller).mkdir()
        for i, name in enumerate(("normal_force", "cartesian_path")):
            _plot(folder / controller / f"{name}.png", f"{controller} {name}", 10 * k + i)
        metrics = {"rms_position_error_mm": 0.2 + k, "rms_force_error_N": 1.5 + 10 * k, "force_overshoot_pct": None,
                   "joint_limit_violations": 0, "realtime_factor": 1.3, "diverged": 0}  # fmt: skip
        (folder / controller / "metrics.json").write_text(json.dumps(metrics))
        comparison[controller] = metrics
    (folder / "comparison.json").write_text(json.dumps(comparison))
    # one real video of the cell (a synthetic motion, rendered and encoded as the real ones)
    cell = build_cell(fr.load("smec6"), {})
    t, q, tool = synthetic_motion(cell, n=1000)
    render_video(cell, folder / "hybrid" / "video.mp4", t, q, tool, np.zeros_like(tool), tool, width=320, height=180,
                 camera=CameraView((0.8, 0.0, 1.0), 3.0, 120.0, -30.0), title="hybrid", progress=False)  # fmt: skip
    write_html_report(folder)
    return folder


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def _tags(text: str) -> list[tuple[str, dict]]:
    parser = _Collect()
    parser.feed(text)
    return parser.tags


def test_the_page_is_static_relative_and_escaped(report):
    page = (report / "index.html").read_text()
    tags = _tags(page)
    names = [tag for tag, _ in tags]
    assert "script" not in names and "link" not in names and "iframe" not in names  # no JS, no fetched CSS
    sources = [attrs.get("src") or attrs.get("href") for tag, attrs in tags if tag in ("img", "video", "a")]
    assert sources and all(not re.match(r"^([a-z]+:|/)", s) for s in sources)  # relative paths only
    assert {"plan/tool_path.png", "hybrid/normal_force.png", "pid/cartesian_path.png", "hybrid/video.mp4"} <= set(
        sources
    )
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &quot;quotes&quot;" in page
    assert "descend &lt;fast&gt;" in page
    assert (
        "Protective stops from 281 states of the free motion: the closest 10.1 mm (tool / obstacle &lt;wall&gt; "
        'at 0.29 s), at least 35 deg inside every joint range; <span class="good">clear</span>'
    ) in page
    assert "Segment approach slowed to 5.410 m/s and 387 deg/s for its protective stops" in page
    assert "obstacle &lt;ram&gt; collide" in page
    # the metrics table: one column per controller, units stated
    table = page.split("<h2>Metrics</h2>", 1)[1].split("</table>", 1)[0]
    assert '<th class="num">hybrid</th><th class="num">pid</th>' in table
    for label, unit in (
        ("RMS position error", "mm"),
        ("RMS normal force error", "N"),
        ("force overshoot at impact", "%"),
    ):
        assert re.search(rf">{re.escape(label)}</td><td class=\"unit\">{re.escape(unit)}</td>", table), label
    assert ">0.200</td>" in table and ">1.200</td>" in table and ">n/a</td>" in table
    assert '<td class="num best">0.200</td>' in table  # the smaller error in bold


def test_chromium_loads_every_image_and_the_video(report, chromium):
    probe_page = report / "probe.html"
    probe_page.write_text((report / "index.html").read_text().replace("</body>", PROBE + "</body>"))
    try:
        done = subprocess.run(
            [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--mute-audio", "--allow-file-access-from-files",
             "--autoplay-policy=no-user-gesture-required", "--virtual-time-budget=5000", "--dump-dom",
             probe_page.as_uri()],
            capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S,
        )  # fmt: skip
    finally:
        probe_page.unlink()
    found = re.search(r'<pre id="probe">(.*?)</pre>', done.stdout, re.S)
    assert found, f"the probe did not run (exit {done.returncode}): {done.stderr[-2000:]}"
    state = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    images = state["images"]
    assert len(images) == 7  # 3 plan plots, 2 per controller
    assert all(i["complete"] and i["width"] > 0 for i in images), images
    videos = state["videos"]
    assert len(videos) == 1 and videos[0]["src"] == "hybrid/video.mp4"
    assert videos[0]["error"] is None and videos[0]["readyState"] >= 1, videos
    _, frames = read_video(report / "hybrid" / "video.mp4")
    assert videos[0]["duration"] == pytest.approx(len(frames) / 30.0, abs=0.05)
    assert videos[0]["width"] == 320


def test_chromium_screenshot_shows_the_page(report, chromium, tmp_path):
    from PIL import Image

    shot = tmp_path / "page.png"
    done = subprocess.run(
        [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--mute-audio", "--hide-scrollbars",
         "--virtual-time-budget=5000", f"--screenshot={shot}", "--window-size=1280,2000", (report / "index.html").as_uri()],
        capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S,
    )  # fmt: skip
    assert shot.exists(), f"no screenshot (exit {done.returncode}): {done.stderr[-2000:]}"
    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
    assert pixels.shape == (2000, 1280, 3)
    assert pixels.std() > 10  # not a blank page
    # the plots are drawn: many distinct colours, and dark text/lines on the light page
    assert len(np.unique(pixels.reshape(-1, 3)[::7], axis=0)) > 200
    assert (pixels.mean(axis=2) < 80).mean() > 0.002


def test_forgepath_run_writes_a_report_that_chromium_shows_with_its_plots_and_videos(tmp_path, chromium):
    """The main job end to end: `forgepath run` (a short scenario, fast videos) writes the report
    folder, and the browser loads every plot and both videos of index.html."""
    import sys

    root = Path(__file__).parent.parent
    out = tmp_path / "report"
    done = subprocess.run([sys.executable, "-m", "forgepath", "run", str(root / "scenarios" / "billet_transfer.yaml"),
                           "-o", str(out), "--video-speed", "4", "-q"],
                          capture_output=True, text=True, timeout=1800, cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    assert "index.html" in done.stdout
    for controller in ("hybrid", "pid"):
        assert (out / controller / "metrics.json").exists() and (out / controller / "video.mp4").stat().st_size > 10_000
    probe_page = out / "probe.html"
    probe_page.write_text((out / "index.html").read_text().replace("</body>", PROBE + "</body>"))
    shown = subprocess.run(
        [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--mute-audio", "--allow-file-access-from-files",
         "--virtual-time-budget=5000", "--dump-dom", probe_page.as_uri()],
        capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S,
    )  # fmt: skip
    found = re.search(r'<pre id="probe">(.*?)</pre>', shown.stdout, re.S)
    assert found, shown.stderr[-2000:]
    state = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert len(state["images"]) >= 10 and all(i["complete"] and i["width"] > 0 for i in state["images"])
    assert sorted(v["src"] for v in state["videos"]) == ["hybrid/video.mp4", "pid/video.mp4"]
    assert all(v["error"] is None and v["readyState"] >= 1 and v["duration"] > 0.5 for v in state["videos"])


def _probe(chromium: str, folder: Path) -> dict:
    """What Chromium made of folder/index.html: each image's and video's state (see PROBE)."""
    probe_page = folder / "probe.html"
    probe_page.write_text((folder / "index.html").read_text().replace("</body>", PROBE + "</body>"))
    try:
        shown = subprocess.run(
            [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--mute-audio", "--allow-file-access-from-files",
             "--virtual-time-budget=5000", "--dump-dom", probe_page.as_uri()],
            capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S,
        )  # fmt: skip
    finally:
        probe_page.unlink()
    found = re.search(r'<pre id="probe">(.*?)</pre>', shown.stdout, re.S)
    assert found, f"the probe did not run (exit {shown.returncode}): {shown.stderr[-2000:]}"
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def test_forgepath_run_with_sweep_adds_the_robustness_section(tmp_path, chromium):
    """`forgepath run --sweep` on a small scenario (a 0.9 s press on a plate: 24 short runs of
    the default sweep): the sweep runs on the run's own plan (it plans nothing) into robustness/
    inside the report folder, and index.html shows its pass rate overall and per dimension
    value and its plots, which Chromium decodes, and links results.csv. A pass rate below
    100 % is a warning naming the failing points; the exit code stays the run's."""
    import sys

    from forgepath.sweep import read_table

    scenario = tmp_path / "tiny_press.yaml"
    scenario.write_text(TINY_PRESS)
    out = tmp_path / "report"
    done = subprocess.run([sys.executable, "-m", "forgepath", "run", str(scenario), "-o", str(out), "--no-video",
                           "--sweep"], capture_output=True, text=True, timeout=900, cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report", "tiny_press.yaml"]  # no staging folder left
    sweep = out / "robustness"
    summary = json.loads((sweep / "summary.json").read_text())
    assert summary["runs"] == 24 and summary["sweep"] == "tiny_press_robustness"
    table = read_table(sweep)
    assert len(table["run_id"]) == 24 and not any(table["plan_s"])  # the run's plan, none made
    assert f"robustness: {summary['passed']} of 24 runs passed" in done.stdout
    if summary["pass_rate"] < 1:
        warning = next(line for line in done.stderr.splitlines() if "robustness pass rate" in line)
        first = min(p for p, status in zip(table["point"], table["status"]) if status != "pass")
        row = table["point"].index(first)  # the first failing point in design order is named
        values = [f"{key}={table[key][row]:g}" for key in ("stiffness_scale", "model_mass_scale")]
        assert "failing points: " in warning and ", ".join(values) in warning, warning

    page = (out / "index.html").read_text()
    section = page.split("<h2>Robustness</h2>", 1)[1].split("<h2>", 1)[0]
    assert f"{100 * summary['pass_rate']:.1f} %</span>: {summary['passed']} passed" in section
    for key, dimension in summary["by_dimension"].items():
        for value in dimension["values"]:
            assert f'<td title="{key}">{dimension["label"]}</td><td>{value["label"]}</td>' in section
    assert '<a href="robustness/results.csv">' in section and (sweep / "results.csv").stat().st_size > 0
    rerun = html.escape(summary["metrics"]["rms_force_error_N"]["worst_run"]["rerun"], quote=True)
    assert f"<code>{rerun}</code>" in section and rerun.startswith("forgepath simulate ")
    plots = sorted(f"robustness/plots/{p.name}" for p in (sweep / "plots").glob("*.png"))
    assert "robustness/plots/pass_map.png" in plots and "robustness/plots/metric_rms_force_error_N.png" in plots
    state = _probe(chromium, out)
    images = {i["src"]: i for i in state["images"]}
    assert set(plots) <= set(images)
    assert all(i["complete"] and i["width"] > 0 for i in images.values()), images

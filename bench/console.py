"""The lab console's figures: click to stop byte, and the page's frame rate against the camera's.

    .venv/bin/python bench/console.py [--clicks 20] [--windows 3] [--window 30] [--time-scale 2]
    .venv/bin/python bench/console.py --screenshot docs/console.png     (the page during a run, a trainer beside)

Needs Debian's Chromium and Selenium (``make test-console`` installs both). The whole sim graph
runs under ``bringup --console`` with the serial line tapped (test_console/console_session.py:
the same graph as the browser test, the real agent with a small policy trained first), and a
headless Chromium holds the console's page.

- **Frame rate**: ``--windows`` times ``--window`` seconds, the distinct camera frames the page
  drew, against the camera's own rate (the sim's ``fps`` on /diagnostics over the same seconds),
  and the CPU each process used. Goal: at least 90% of the camera's 15 Hz frames shown.
- **Click to stop byte**: ``--clicks`` times, while the robot moves, a click on E-STOP; from the
  click event in the page (its ``timeStamp`` on the wall clock) to the stop byte read on the
  tapped line. Between two clicks: release (two clicks), resume, and wait for the next move.
  Goal: max at most 0.5 s.

Writes docs/bench/console.md (``--out``).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

import fragment

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test_console"))
from console_session import ConsoleGraph, chromium, chromium_available, train_policy, wait_for_motion  # noqa: E402

from gridnav_bringup import supervise  # noqa: E402

GOAL_CLICK_MAX_S = 0.5
GOAL_FRAME_SHARE = 0.9
CAMERA_HZ = 15.0


def wait_until(predicate, timeout: float, what: str, every: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise SystemExit(f"console bench: {what} within {timeout:g} s")


class Diagnostics:
    """The sim's reported camera rate, heard on /diagnostics in a context of this process."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from gridnav_core import interfaces as ifc
        from gridnav_core.node import new_context, read_diagnostics, spin_in_background

        self.context = new_context(domain)
        self.node = rclpy.create_node("console_bench", context=self.context)
        self.fps: list[tuple[float, float]] = []   # (monotonic, the sim's fps)
        self.console: list[tuple[float, dict]] = []   # (monotonic, the console's values)

        def store(msg):
            for s in read_diagnostics(msg):
                if s.name == "sim":
                    self.fps.append((time.monotonic(), float(s.value("fps"))))
                elif s.name == "console":
                    self.console.append((time.monotonic(), dict(s.values)))
        t = ifc.DIAGNOSTICS
        self.node.create_subscription(t.msg_type, t.name, store, t.sub_qos())
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        spin_in_background(executor, self.context)

    def mean_fps(self, start: float, end: float) -> float | None:
        # a report's rate covers the second before it
        values = [f for t, f in self.fps if start + 1.0 <= t <= end]
        return statistics.fmean(values) if values else None

    def console_counts(self, start: float, end: float) -> dict:
        """How many camera frames the console heard, and sent to the page, between two reports in the window."""
        inside = [v for t, v in self.console if start <= t <= end]
        if len(inside) < 2:
            return {}
        first, last = inside[0], inside[-1]
        return {k: int(last[k]) - int(first[k]) for k in ("camera frames", "frames to pages")}

    def close(self) -> None:
        import rclpy
        rclpy.try_shutdown(context=self.context)


def cpu_seconds(pids) -> float:
    """User and system CPU seconds the processes have used so far (those gone count 0)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])   # utime, stime
    return total / tick


def processes(graph: ConsoleGraph, profile: Path) -> dict[str, list[int]]:
    """The pids of the graph's nodes (bringup's "started NAME (pid N)" lines) and of the Chromium on ``profile``."""
    found = {name: [int(pid)] for name, pid in re.findall(r"\[bringup\] started (\w+) \(pid (\d+)\)", graph.output())}
    found["chromium"] = [int(d.name) for d in Path("/proc").iterdir() if d.name.isdigit() and _cmdline_has(d, str(profile))]
    return found


def _cmdline_has(proc: Path, text: str) -> bool:
    try:
        return text in (proc / "cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return False


def measure_frames(driver, diagnostics: Diagnostics, window: float, pids: dict[str, list[int]]) -> dict:
    wait_until(lambda: driver.execute_script("return window.gridnavConsole.frames") > 10, 60, "no camera frames drawn")
    now = "performance.timeOrigin + performance.now()"
    # The page's own clock and counters, each read in one script: a WebDriver call can take a second here.
    page_start, received0 = driver.execute_script(f"return [{now}, window.gridnavConsole.framesReceived]")
    start = time.monotonic()
    cpu0 = {name: cpu_seconds(p) for name, p in pids.items()}
    time.sleep(window)   # the window is the measurement
    end = time.monotonic()
    cpu = {name: (cpu_seconds(p) - cpu0[name]) / (end - start) for name, p in pids.items()}
    page_end, received1, log = driver.execute_script(
        f"return [{now}, window.gridnavConsole.framesReceived, window.gridnavConsole.frameLog]")
    seconds = (page_end - page_start) / 1000
    drawn = sum(1 for _, _, at in log if page_start <= at <= page_end)
    return {"window": seconds, "drawn": drawn, "received": received1 - received0, "drawn_hz": drawn / seconds,
            "camera_hz": diagnostics.mean_fps(start, end), "console": diagnostics.console_counts(start, end),
            "cpu": cpu}


def measure_clicks(driver, graph: ConsoleGraph, clicks: int) -> list[dict]:
    offset = time.time() - time.monotonic()   # the tap's monotonic times on the page's wall clock
    results = []
    estop, release, resume = (driver.find_element("id", i) for i in ("estop", "release", "resume"))
    for i in range(clicks):
        if wait_for_motion(graph.tap, 60, since=time.monotonic()) is None:
            raise SystemExit(f"console bench: the robot did not move before click {i + 1}\n{graph.output()[-3000:]}")
        before = len(driver.execute_script("return window.gridnavConsole.clicks"))
        called = time.monotonic()
        estop.click()
        stop = graph.tap.wait_for(lambda log: next((t for t, c in log if t >= called and c == "stop"), None), 10)
        if stop is None:
            raise SystemExit(f"console bench: no stop byte after click {i + 1}")
        click = driver.execute_script("return window.gridnavConsole.clicks")[before]
        results.append({"click_to_stop": stop + offset - click["at"] / 1000, "call_to_stop": stop - called})
        wait_until(lambda: driver.find_element("id", "bridge-status").get_attribute("data-status") == "estop", 30,
                   "the page did not show estop")
        wait_until(lambda: release.get_attribute("disabled") is None, 30, "release not offered")
        release.click()
        release.click()
        wait_until(lambda: driver.find_element("id", "bridge-status").get_attribute("data-status") != "estop", 30,
                   "the release did not come through")
        resume.click()
        wait_until(lambda: driver.find_element("id", "agent-status").text == "running", 30, "the agent did not resume")
    return results


def screenshot(graph: ConsoleGraph, driver, path: Path, domain: int, workdir: Path) -> None:
    """The page during a run, with a trainer beside it (the accuracy curve) on the same domain."""
    trainer = supervise.Process([supervise.find_executable("trainer"), "--ros-args", "-p", "episodes:=3000",
                                 "-p", "eval_every:=250", "-p", "test_episodes:=200", "-p", f"run_dir:={workdir}/train",
                                 "-p", "tensorboard:=false"], name="trainer", env=supervise.ros_env(domain),
                                log_path=workdir / "trainer.log")
    try:
        wait_until(lambda: driver.execute_script(
            "const t = window.gridnavConsole.sections.training; return t && t.evals.length >= 4"), 600,
            "the trainer gave fewer than 4 evaluations", every=1.0)
        wait_until(lambda: int(driver.find_element("id", "episode-count").text) >= 5, 300, "fewer than 5 episodes")
        wait_until(lambda: len(driver.execute_script("return window.gridnavConsole.sections.path.points")) >= 3, 60,
                   "no path drawn")
        driver.save_screenshot(str(path))
        print(f"wrote {path}")
    finally:
        trainer.interrupt()
        trainer.wait(30)
        trainer.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clicks", type=int, default=20)
    ap.add_argument("--windows", type=int, default=3, help="frame-rate windows, one after the other")
    ap.add_argument("--window", type=float, default=30.0, help="seconds of frames counted in each")
    ap.add_argument("--time-scale", type=float, default=2.0)
    ap.add_argument("--out", default="console.md", help="the fragment's name in docs/bench/")
    ap.add_argument("--screenshot", metavar="PNG", help="only save a screenshot of the page during a run")
    args = ap.parse_args()
    reason = chromium_available()
    if reason:
        ap.error(f"needs Chromium and Selenium: {reason}")
    with tempfile.TemporaryDirectory(prefix="gridnav-console-bench-") as tmp:
        tmp = Path(tmp)
        policy = train_policy(tmp / "policy", episodes=600)
        claim = supervise.claim_domain()
        diagnostics = Diagnostics(claim.domain)
        try:
            with ConsoleGraph(policy, claim.domain, tmp, time_scale=args.time_scale) as graph:
                driver = chromium(tmp / "profile")
                try:
                    driver.get(graph.url)
                    wait_until(lambda: driver.find_element("id", "link").get_attribute("data-link") == "open", 60,
                               "the page's socket did not open")
                    if args.screenshot:
                        screenshot(graph, driver, Path(args.screenshot), claim.domain, tmp)
                        return 0
                    pids = processes(graph, tmp / "profile")
                    frames = [measure_frames(driver, diagnostics, args.window, pids) for _ in range(args.windows)]
                    print(f"frames: {frames}", flush=True)
                    clicks = measure_clicks(driver, graph, args.clicks)
                finally:
                    driver.quit()
                graph.stop()
        finally:
            diagnostics.close()
            claim.release()
    write(args, frames, clicks)
    return 0


def write(args, frames: list[dict], clicks: list[dict]) -> None:
    times = [c["click_to_stop"] for c in clicks]
    calls = [c["call_to_stop"] for c in clicks]
    for f in frames:
        f["share"] = f["drawn_hz"] / f["camera_hz"] if f["camera_hz"] else float("nan")
    shares = [f["share"] for f in frames]
    command = f".venv/bin/python bench/console.py --clicks {args.clicks} --windows {args.windows} " \
              f"--window {args.window:g} --time-scale {args.time_scale:g}"
    lines = ["# The lab console: click to stop byte, and the page's frame rate", "",
             f"Command: `{command}`  ", fragment.machine("headless Chromium (Debian) through Selenium"), "",
             "The whole sim graph under `bringup --console` (sim in serial mode at a 15 Hz camera, perception, the "
             f"agent with a small `fast` policy, the Firebird bridge, the console), time scale {args.time_scale:g}, "
             "the serial line between the bridge and the sim tapped; a headless Chromium on the console's page, on "
             "the same 2 cores.", "",
             "| figure | value | goal |", "|---|---|---|",
             f"| click on E-STOP to the stop byte on the line, {len(times)} clicks mid-move: median / max | "
             f"{statistics.median(times) * 1e3:.0f} / {max(times) * 1e3:.0f} ms | max at most "
             f"{GOAL_CLICK_MAX_S * 1e3:.0f} ms: {'met' if max(times) <= GOAL_CLICK_MAX_S else 'NOT met'} |",
             f"| the same from Selenium's click call (WebDriver's round trip included): median / max | "
             f"{statistics.median(calls) * 1e3:.0f} / {max(calls) * 1e3:.0f} ms | |",
             f"| frames shown of the camera's, {len(frames)} windows of {args.window:g} s: worst / median | "
             f"{100 * min(shares):.0f}% / {100 * statistics.median(shares):.0f}% | at least "
             f"{100 * GOAL_FRAME_SHARE:.0f}%: {'met' if min(shares) >= GOAL_FRAME_SHARE else 'NOT met'} |", "",
             "| window | camera (the sim's fps on /diagnostics) | heard by the console, sent to the page | received by "
             "the page | drawn | shown | CPU, cores (1.0: one core busy) |", "|---|---|---|---|---|---|---|"]
    for i, f in enumerate(frames, 1):
        console = f["console"]
        cpu = ", ".join(f"{name} {cores:.2f}" for name, cores in sorted(f["cpu"].items(), key=lambda kv: -kv[1]))
        lines.append(f"| {i} | {f['camera_hz']:.1f} per s | {console.get('camera frames', '?')}, "
                     f"{console.get('frames to pages', '?')} | {f['received']} | {f['drawn']} ({f['drawn_hz']:.1f} per "
                     f"s) | {100 * f['share']:.0f}% | {cpu} |")
    lines += ["", "Click times run from the click event in the page (`event.timeStamp` on the wall clock) to the stop "
              "byte read from the tapped line (the tap polls every 2 ms). Frames: distinct frame numbers the page "
              "drew on its canvas; a frame that comes while the last is being decoded replaces any waiting one, and "
              "the console's camera reader keeps the newest frame only. The console's counts are between two of its "
              "reports inside the window (a little shorter). CPU: user and system time of each process over the "
              "window (chromium: all the browser's processes)."]
    fragment.write(args.out, lines)


if __name__ == "__main__":
    raise SystemExit(main())

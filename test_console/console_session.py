"""A running sim graph with the lab console, and a headless Chromium on its page: for the browser test and bench/console.py.

- :func:`train_policy`: a small ``fast`` policy (seconds), so the real agent drives (its latched
  stop and resume rules are what the console's controls must meet).
- :class:`ConsoleGraph`: ``bringup --console -1`` on the whole sim graph (sim in serial mode,
  perception, the agent, the Firebird bridge, the console) on a domain of its own, with the
  serial line tapped (:class:`gridnav_firebird.emulator.LineTap`): the bridge writes to the tap,
  the tap records every command with its time and passes it on to the sim's emulated firmware,
  so the robot moves and every byte that reached it is known.
- :func:`chromium`: Debian's Chromium through chromium-driver and Selenium, headless, with a
  fresh profile and nothing that reaches the network.

No ``playwright install``, no downloaded browser: /usr/bin/chromium and /usr/bin/chromedriver
come from the distribution (``make test-console`` installs them with apt-get).
"""

from __future__ import annotations

import re
import tempfile
import time
from pathlib import Path

import yaml

from gridnav_bringup import supervise
from gridnav_core import config

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-extensions",
                  "--disable-default-apps", "--disable-dev-shm-usage", "--window-size=1400,1000")
URL_LINE = re.compile(r"console: open (http://\S+)")
PORT_LINE = re.compile(r"\[sim\]\s+serial port: (\S+)")
MOTION = ("forward", "back", "left", "right")


def train_policy(folder: Path, episodes: int = 600) -> Path:
    """A ``fast`` policy on the paper's hardest scenario: good enough to reach the goal most of the time."""
    import torch

    from gridnav_agent.trainer import RunSettings, Trainer

    torch.set_num_threads(1)
    t = Trainer(RunSettings(scenario="dynamic-dynamic", obstacles="random", episodes=episodes, preset="fast",
                            eval_every=0, test_episodes=100, run_dir=str(folder), tensorboard=False))
    while not t.done:
        t.train_for(5)
    return t.finish()


def chromium_available() -> str | None:
    """Why the browser cannot run here (None: it can)."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if missing:
        return f"no {', '.join(missing)} (apt-get install chromium chromium-driver; make test-console does)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "no selenium (pip install -r requirements-console.txt; make test-console does)"
    return None


def chromium(profile: Path):
    """A headless Chromium of the distribution, driven by Selenium, with a fresh profile in ``profile``."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    log = tempfile.NamedTemporaryFile(prefix="chromedriver-", suffix=".log", delete=False)
    log.close()
    # The driver's path given: Selenium does not look for (or download) one itself.
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER), log_output=log.name), options=options)


def graph_config(path: Path, tap_port: str, sim: dict | None = None, agent: dict | None = None) -> Path:
    """config/bringup.yaml with the bridge on the tap, and the sim's and the agent's parameters changed."""
    data = yaml.safe_load(config.config_path("bringup.yaml").read_text())
    for entry in data["nodes"]:
        if entry["name"] == "firebird_bridge":
            entry["parameters"]["port"] = tap_port
        if entry["name"] == "sim" and sim:
            entry["parameters"].update(sim)
        if entry["name"] == "agent" and agent:
            entry["parameters"].update(agent)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


class ConsoleGraph:
    """``bringup --console -1`` on the sim graph with the serial line tapped; a context manager.

    ``url``: the console's URL with its token (from its first line); ``tap``: the line
    (``tap.snapshot()`` is ``[(monotonic time, command), ...]``); ``bringup``: the process.
    """

    def __init__(self, policy: Path, domain: int, workdir: Path, *, time_scale: float = 2.0,
                 sim: dict | None = None, agent: dict | None = None, extra: tuple[str, ...] = (),
                 start_timeout: float = 90.0, log_path: Path | None = None):
        from gridnav_firebird.emulator import LineTap

        self.tap = LineTap()
        self.domain = domain
        cfg = graph_config(workdir / "bringup-console.yaml", self.tap.device_path,
                           {"camera_rate": 15.0, "reset_pause": 1.0, **(sim or {})}, agent)
        argv = [supervise.find_executable("bringup"), "--config", str(cfg), "--policy", str(policy),
                "--time-scale", str(time_scale), "--domain-id", str(domain), "--console", "-1", *extra]
        self.bringup = supervise.Process(argv, name="bringup", env=supervise.ros_env(domain), cwd=workdir,
                                         log_path=log_path or workdir / "bringup-console.log")
        try:
            port = self.wait_for(PORT_LINE, start_timeout).group(1)
            self.tap.connect(port)
            self.url = self.wait_for(URL_LINE, start_timeout).group(1)
        except BaseException:
            self.close()
            raise
        self.port = int(re.search(r":(\d+)/", self.url).group(1))
        self.origin = f"http://127.0.0.1:{self.port}"

    def wait_for(self, pattern: re.Pattern, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            match = pattern.search(self.bringup.output())
            if match:
                return match
            if not self.bringup.alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"bringup printed no /{pattern.pattern}/ within {timeout:g} s "
                             f"(alive: {self.bringup.alive()}):\n{self.bringup.output()[-4000:]}")

    def output(self) -> str:
        return self.bringup.output()

    def stop(self, timeout: float = 30.0) -> int | None:
        """Ctrl-C, as a person would; bringup's exit status."""
        self.bringup.interrupt()
        return self.bringup.wait(timeout)

    def close(self) -> None:
        self.bringup.kill()
        self.bringup.finish_output()
        self.tap.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def last_command(tap) -> str | None:
    log = tap.snapshot()
    return log[-1][1] if log else None


def wait_for_motion(tap, timeout: float, since: float | None = None) -> float | None:
    """The time of the first motion command (after ``since``), within ``timeout``."""
    return tap.wait_for(lambda log: next((t for t, c in log if c in MOTION and (since is None or t > since)), None),
                        timeout)
